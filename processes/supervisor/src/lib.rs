//! Supervisor: launches the process set from a pipeline TOML, restarts, cleans up, collects latency
