//! Radar ingest: DCA1000 UDP, .bin file or simulated ADC frames published as AdcFrame
