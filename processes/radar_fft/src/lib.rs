//! Range-azimuth-Doppler FFT: AdcFrame to RadCube
