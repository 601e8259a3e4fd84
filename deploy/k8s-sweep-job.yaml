# A Kubernetes Indexed Job: pod i runs shard i of the sweep. tpm reads the index from
# JOB_COMPLETION_INDEX (set by Kubernetes) and the shard count from TPM_SHARD_COUNT, which must
# equal `completions` (Kubernetes gives a pod no variable for it). The image is
# deploy/Dockerfile's, tagged `tpm` and pushed where the cluster's nodes pull from; the shards
# write to one volume, the claim below.
#   kubectl apply -f deploy/k8s-sweep-job.yaml
#   kubectl wait --for=condition=complete job/tpm-sweep --timeout=2h
# then, in any pod that mounts the volume:
#   tpm sweep merge /results/shard-* --out /results/merged
# More shards: change `completions`, `parallelism` and TPM_SHARD_COUNT together.
# `python3 deploy/k8s-local.py deploy/k8s-sweep-job.yaml` checks that they agree
# (docs/deploy.md).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tpm-sweep-results
spec:
  # Pods on several nodes write to it at once: a storage class with ReadWriteMany (NFS,
  # CephFS, a cloud file store). On a one-node cluster ReadWriteOnce serves too.
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 2Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: tpm-sweep
spec:
  completionMode: Indexed
  completions: 10
  parallelism: 10
  backoffLimit: 20
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: tpm:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: TPM_SHARD_COUNT
              value: "10"
          command: ["sh", "-c"]
          args:
            - tpm sweep scenes/sweeps/cluttered.toml --out "/results/shard-$JOB_COMPLETION_INDEX" --shard auto --jobs 2
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: tpm-sweep-results
