//! iceoryx2 plumbing shared by every rcmot process: node, sized services, event waits, telemetry, latency histograms
