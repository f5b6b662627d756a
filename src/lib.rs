//! Root package of the rcmot workspace: owns `tests/` and `benches/`.
