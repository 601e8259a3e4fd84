//! One physics step of the 7-DOF arm with one ball obstacle.
fn main() {}
