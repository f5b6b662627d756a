//! DCA1000 raw `.bin` capture format (see DESIGN.md).
