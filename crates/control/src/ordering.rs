//! Regions with hysteresis, and the critical/dangerous reordering of §3.2 as DESIGN.md reads it.

use crate::record::Region;

/// Thresholds of §3: D (critical) < d (dangerous), and the hysteresis band h on leaving.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thresholds {
    pub critical: f64,
    pub dangerous: f64,
    pub hysteresis: f64,
}

impl Thresholds {
    /// The region of `distance` given the region the point was in last tick. Entering a closer
    /// region happens at its threshold; leaving it needs the threshold plus `hysteresis`.
    pub fn classify(&self, distance: f64, previous: Region) -> Region {
        let h = self.hysteresis;
        // NaN is never produced upstream; treat it as the worst case anyway.
        if distance.is_nan() {
            return Region::Critical;
        }
        match previous {
            Region::Critical if distance < self.critical + h => Region::Critical,
            Region::Critical | Region::Dangerous if distance < self.critical => Region::Critical,
            Region::Critical | Region::Dangerous if distance < self.dangerous + h => {
                Region::Dangerous
            }
            Region::Safe if distance < self.critical => Region::Critical,
            Region::Safe if distance < self.dangerous => Region::Dangerous,
            _ => Region::Safe,
        }
    }
}

/// What the reordering needs to know of one task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Index of the task (configuration order: 0 = end-effector, 1 = elevation, then the
    /// control points). The configuration order is the base order of the stack.
    pub task: usize,
    /// Cost of §3.1: the distance of the task's point (d + 1 for the elevation).
    pub cost: f64,
    pub region: Region,
    /// The task belongs to the critical sub-stack regardless of its region (the end-effector,
    /// DESIGN.md: "the end-effector task starts in the critical sub-stack").
    pub pinned_critical: bool,
    /// The task is always the last of the stack (the elevation, whose cost d + 1 "will never
    /// overcome the others, which are associated with collision avoidance", §3.1).
    pub pinned_last: bool,
    /// The task is in the stack this tick (policy decided).
    pub in_stack: bool,
}

/// §3.2: stack = stack_c ++ stack_d, where
/// - stack_c holds the pinned tasks and every critical one, sorted by cost (distance), closest first;
/// - stack_d holds the dangerous tasks sorted by cost, then the safe ones in base order (those
///   outside the dangerous region are not reordered), then the pinned-last task (the
///   elevation, below every collision task).
///
/// Ties keep base order (the sort is stable). Writes task indices into `order` (cleared first);
/// allocates nothing when `order` has the capacity for all candidates.
pub fn reorder(candidates: &[Candidate], order: &mut Vec<usize>) {
    order.clear();
    let group = |c: &Candidate| {
        if c.pinned_critical || c.region == Region::Critical {
            0
        } else if c.pinned_last {
            3
        } else if c.region == Region::Dangerous {
            1
        } else {
            2
        }
    };
    order.extend(candidates.iter().filter(|c| c.in_stack).map(|c| c.task));
    // Insertion sort: stable, in place, and the stacks hold a handful of tasks.
    let key = |task: usize| {
        let c = candidates
            .iter()
            .find(|c| c.task == task)
            .expect("task comes from candidates");
        let g = group(c);
        (g, if g >= 2 { 0.0 } else { c.cost })
    };
    for i in 1..order.len() {
        let mut j = i;
        while j > 0 && precedes(key(order[j]), key(order[j - 1])) {
            order.swap(j, j - 1);
            j -= 1;
        }
    }
}

fn precedes(a: (u8, f64), b: (u8, f64)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: Thresholds = Thresholds {
        critical: 0.1,
        dangerous: 0.2,
        hysteresis: 0.01,
    };

    fn candidates(distances: &[f64]) -> Vec<Candidate> {
        // Task 0: end-effector at distances[0]; task 1: elevation; tasks 2..: control points.
        let mut v = vec![
            Candidate {
                task: 0,
                cost: distances[0],
                region: T.classify(distances[0], Region::Safe),
                pinned_critical: true,
                pinned_last: false,
                in_stack: true,
            },
            Candidate {
                task: 1,
                cost: T.dangerous + 1.0,
                region: Region::Safe,
                pinned_critical: false,
                pinned_last: true,
                in_stack: true,
            },
        ];
        for (i, &d) in distances[1..].iter().enumerate() {
            v.push(Candidate {
                task: i + 2,
                cost: d,
                region: T.classify(d, Region::Safe),
                pinned_critical: false,
                pinned_last: false,
                in_stack: true,
            });
        }
        v
    }

    fn order_of(distances: &[f64]) -> Vec<usize> {
        let mut order = Vec::with_capacity(8);
        reorder(&candidates(distances), &mut order);
        order
    }

    #[test]
    fn all_safe_keeps_the_base_order_with_the_elevation_last() {
        assert_eq!(order_of(&[0.5, 0.9, 0.3, 0.7]), vec![0, 2, 3, 4, 1]);
    }

    #[test]
    fn one_dangerous_point_rises_to_second_place_under_the_end_effector() {
        assert_eq!(order_of(&[0.5, 0.9, 0.3, 0.15]), vec![0, 4, 2, 3, 1]);
        // Even when the end-effector is farther from the obstacle than the dangerous point.
        assert_eq!(order_of(&[0.9, 0.7, 0.3, 0.12]), vec![0, 4, 2, 3, 1]);
    }

    #[test]
    fn a_critical_point_closer_than_the_end_effector_overtakes_it() {
        assert_eq!(order_of(&[0.5, 0.9, 0.05, 0.7]), vec![3, 0, 2, 4, 1]);
        // A critical point farther than the end-effector does not.
        assert_eq!(order_of(&[0.03, 0.9, 0.05, 0.7]), vec![0, 3, 2, 4, 1]);
    }

    #[test]
    fn several_critical_points_are_sorted_by_distance() {
        assert_eq!(order_of(&[0.5, 0.08, 0.02, 0.05]), vec![3, 4, 2, 0, 1]);
        // Critical, then dangerous, each sorted; then the safe ones in base order; elevation last.
        assert_eq!(
            order_of(&[0.5, 0.15, 0.07, 0.9, 0.12]),
            vec![3, 0, 5, 2, 4, 1]
        );
    }

    #[test]
    fn tasks_out_of_the_stack_are_left_out() {
        let mut c = candidates(&[0.5, 0.9, 0.15, 0.7]);
        c[2].in_stack = false;
        c[4].in_stack = false;
        let mut order = Vec::new();
        reorder(&c, &mut order);
        assert_eq!(order, vec![0, 3, 1]);
    }

    #[test]
    fn hysteresis_delays_leaving_but_not_entering() {
        use Region::*;
        assert_eq!(T.classify(0.199, Safe), Dangerous);
        assert_eq!(
            T.classify(0.205, Dangerous),
            Dangerous,
            "inside the band: stays"
        );
        assert_eq!(T.classify(0.211, Dangerous), Safe);
        assert_eq!(T.classify(0.105, Critical), Critical);
        assert_eq!(T.classify(0.111, Critical), Dangerous);
        assert_eq!(T.classify(0.25, Critical), Safe);
        assert_eq!(T.classify(0.05, Safe), Critical);
        assert_eq!(
            T.classify(0.205, Safe),
            Safe,
            "entering needs the threshold itself"
        );
    }

    /// A point hovering on d with noise smaller than the band changes region once.
    #[test]
    fn a_point_on_the_boundary_does_not_chatter() {
        let mut region = Region::Safe;
        let mut changes = 0;
        for i in 0..10_000 {
            let noise = 0.004 * ((i as f64) * 0.7).sin();
            let next = T.classify(T.dangerous + noise, region);
            changes += usize::from(next != region);
            region = next;
        }
        assert!(changes <= 1, "{changes} region changes");
    }
}
