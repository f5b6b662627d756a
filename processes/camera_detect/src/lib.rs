//! Camera detection: csv, simulated or images through a YOLO ONNX model
