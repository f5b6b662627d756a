//! DCA1000 UDP data packets and frame reassembly.
