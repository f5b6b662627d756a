//! ONNX Runtime (ort, load-dynamic) initialisation and YOLO decoding shared by the detectors
