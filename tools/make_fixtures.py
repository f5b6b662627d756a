#!/usr/bin/env python3
"""Builds the tiny ONNX model fixtures under fixtures/models/ (run: .venv/bin/python tools/make_fixtures.py).

They test decoding, NMS and plumbing, not accuracy. Every output is known in closed form:

- yolov5_const.onnx: input `images` f32 [1,3,64,64] -> `output0` [1,4,7] (YOLOv5 layout, C = 2):
  the constant V5_ROWS below (+ 0 * mean(images), so the input is used).
- yolov8_const.onnx: same candidates in the YOLOv8 layout [1,6,4] (class scores = V5 class
  probabilities, no objectness).
- yolo_bad_shape.onnx: input [1,3,64,64] -> output [1,7] (fits neither layout).
- image_feature.onnx: input `image` [1,3,32,32] -> `feature` [1,128] = mean_rgb(image) @ W,
  W[c, j] = cos(0.1 * (j + 1) * (c + 1)).
- cfd_head.onnx: inputs `radar_feature` [N,128], `camera_feature` [N,128] -> `score` [N,1]:
  concat -> MatMul W1 (256x256, [[I, -I], [-I, I]]) -> Relu -> MatMul W2 (256x1, all -1) + 4
  -> Sigmoid, i.e. score = sigmoid(4 - sum|r - c|).
- yolo_fixture.names: the class names of the two YOLO fixtures (`person`, `car`).
- yolov10_e2e.onnx: input [1,3,64,64] -> `output0` [1,4,6], the end-to-end layout (YOLOv10 /
  `nms=True`): rows E2E_ROWS (x0, y0, x1, y1, score, class), with ultralytics metadata
  `names` = {0: 'person', 1: 'car', 2: 'traffic light'} (class 2 is not an rcmot class) and
  `end2end` = True.
- yolov8_f16.onnx: f16 input [1,3,64,64] -> f16 output [1,6,4]: yolov8_const in half precision
  (a `half=True` export), metadata names {0: 'person', 1: 'car'}.
- yolo_e2e_mean.onnx: input [1,3,64,64] -> [1,1,6] = one box (8, 8, 24, 40), score = mean of the
  R plane of the input, class 0 (`names` {0: 'car'}): the score shows what the letterbox wrote.
- yolo_nhwc.onnx: input [1,64,64,3] (channels last) -> [1,6,4]: refused at load.
- yolov8_640_bench.onnx: the shapes of a COCO YOLOv8n export, input [1,3,640,640] -> [1,84,8400],
  every candidate the same column (box 320,320,64,64, class scores 0.01, below the default
  threshold), built with Expand so the file stays tiny: benches/ort_yolo.rs times the pixel
  path's letterbox and a full-size decode with it (ONNX Runtime's run is near free here).
"""

import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures", "models")
OPSET = [helper.make_opsetid("", 17)]

V5_ROWS = np.array(
    [
        [20.0, 20.0, 10.0, 10.0, 0.9, 0.1, 0.8],  # A: class 1 (car), score 0.72
        [21.0, 20.0, 10.0, 10.0, 0.8, 0.1, 0.7],  # overlaps A, class 1, 0.56 -> NMS drops it
        [44.0, 40.0, 8.0, 16.0, 0.8, 0.7, 0.1],  # B: class 0 (person), 0.56
        [50.0, 10.0, 8.0, 12.0, 0.1, 0.9, 0.1],  # 0.09 < 0.25 -> below threshold
    ],
    dtype=np.float32,
)


def save(model, name):
    model.ir_version = 8
    onnx.checker.check_model(model)
    path = os.path.join(OUT, name)
    onnx.save(model, path)
    print("wrote", os.path.relpath(path), os.path.getsize(path), "bytes")


def const_yolo(name, const, out_shape):
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])
    output = helper.make_tensor_value_info("output0", TensorProto.FLOAT, out_shape)
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["table", "m0"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(const.astype(np.float32), "table"),
        numpy_helper.from_array(np.array([0.0], dtype=np.float32), "zero"),
    ]
    g = helper.make_graph(nodes, name, [images], [output], inits)
    save(helper.make_model(g, opset_imports=OPSET, producer_name="rcmot-fixtures"), name + ".onnx")


E2E_ROWS = np.array(
    [
        [10.0, 12.0, 30.0, 52.0, 0.9, 1.0],  # car
        [40.0, 8.0, 48.0, 40.0, 0.6, 0.0],  # person
        [2.0, 2.0, 6.0, 12.0, 0.8, 2.0],  # traffic light: not an rcmot class, dropped
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # padding row of a fixed-size output
    ],
    dtype=np.float32,
)


def with_meta(model, meta):
    helper.set_model_props(model, meta)
    return model


def e2e_const():
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])
    output = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 4, 6])
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["table", "m0"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(E2E_ROWS[None], "table"),
        numpy_helper.from_array(np.array([0.0], dtype=np.float32), "zero"),
    ]
    g = helper.make_graph(nodes, "yolov10_e2e", [images], [output], inits)
    m = helper.make_model(g, opset_imports=OPSET, producer_name="rcmot-fixtures")
    meta = {"names": "{0: 'person', 1: 'car', 2: 'traffic light'}", "end2end": "True", "task": "detect"}
    save(with_meta(m, meta), "yolov10_e2e.onnx")


def v8_f16(v8):
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT16, [1, 3, 64, 64])
    output = helper.make_tensor_value_info("output0", TensorProto.FLOAT16, [1, 6, 4])
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["table", "m0"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(v8.astype(np.float16), "table"),
        numpy_helper.from_array(np.array([0.0], dtype=np.float16), "zero"),
    ]
    g = helper.make_graph(nodes, "yolov8_f16", [images], [output], inits)
    m = helper.make_model(g, opset_imports=OPSET, producer_name="rcmot-fixtures")
    save(with_meta(m, {"names": "{0: 'person', 1: 'car'}", "args": "{'half': True, 'nms': False}"}), "yolov8_f16.onnx")


def e2e_mean():
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])
    output = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 1, 6])
    nodes = [
        helper.make_node("Slice", ["images", "s0", "s1", "ax"], ["r"]),
        helper.make_node("ReduceMean", ["r"], ["m"], axes=[1, 2, 3], keepdims=1),  # [1,1,1,1]
        helper.make_node("Reshape", ["m", "shape"], ["score"]),  # [1,1,1]
        helper.make_node("Concat", ["box", "score", "cls"], ["output0"], axis=2),
    ]
    inits = [
        numpy_helper.from_array(np.array([0], dtype=np.int64), "s0"),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "s1"),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "ax"),
        numpy_helper.from_array(np.array([1, 1, 1], dtype=np.int64), "shape"),
        numpy_helper.from_array(np.array([[[8.0, 8.0, 24.0, 40.0]]], dtype=np.float32), "box"),
        numpy_helper.from_array(np.array([[[0.0]]], dtype=np.float32), "cls"),
    ]
    g = helper.make_graph(nodes, "yolo_e2e_mean", [images], [output], inits)
    m = helper.make_model(g, opset_imports=OPSET, producer_name="rcmot-fixtures")
    save(with_meta(m, {"names": "{0: 'car'}", "end2end": "True"}), "yolo_e2e_mean.onnx")


def nhwc(v8):
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 64, 64, 3])
    output = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 6, 4])
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["table", "m0"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(v8.astype(np.float32), "table"),
        numpy_helper.from_array(np.array([0.0], dtype=np.float32), "zero"),
    ]
    g = helper.make_graph(nodes, "yolo_nhwc", [images], [output], inits)
    save(helper.make_model(g, opset_imports=OPSET, producer_name="rcmot-fixtures"), "yolo_nhwc.onnx")


def v8_640_bench():
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 640, 640])
    output = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 84, 8400])
    col = np.full((1, 84, 1), 0.01, dtype=np.float32)
    col[0, :4, 0] = [320.0, 320.0, 64.0, 64.0]
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Expand", ["col", "shape"], ["grid"]),
        helper.make_node("Add", ["grid", "m0"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(col, "col"),
        numpy_helper.from_array(np.array([1, 84, 8400], dtype=np.int64), "shape"),
        numpy_helper.from_array(np.array([0.0], dtype=np.float32), "zero"),
    ]
    g = helper.make_graph(nodes, "yolov8_640_bench", [images], [output], inits)
    m = helper.make_model(g, opset_imports=OPSET, producer_name="rcmot-fixtures")
    names = "{" + ", ".join(f"{i}: 'class{i}'" for i in range(80)) + "}"
    save(with_meta(m, {"names": names}), "yolov8_640_bench.onnx")


def image_feature():
    image = helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 32, 32])
    feature = helper.make_tensor_value_info("feature", TensorProto.FLOAT, [1, 128])
    c = np.arange(3)[:, None] + 1.0
    j = np.arange(128)[None, :] + 1.0
    w = np.cos(0.1 * j * c).astype(np.float32)
    nodes = [
        helper.make_node("ReduceMean", ["image"], ["m"], axes=[2, 3], keepdims=0),
        helper.make_node("MatMul", ["m", "W"], ["feature"]),
    ]
    g = helper.make_graph(nodes, "image_feature", [image], [feature], [numpy_helper.from_array(w, "W")])
    save(helper.make_model(g, opset_imports=OPSET, producer_name="rcmot-fixtures"), "image_feature.onnx")


def cfd_head():
    r = helper.make_tensor_value_info("radar_feature", TensorProto.FLOAT, ["N", 128])
    c = helper.make_tensor_value_info("camera_feature", TensorProto.FLOAT, ["N", 128])
    s = helper.make_tensor_value_info("score", TensorProto.FLOAT, ["N", 1])
    eye = np.eye(128, dtype=np.float32)
    w1 = np.block([[eye, -eye], [-eye, eye]]).astype(np.float32)
    w2 = -np.ones((256, 1), dtype=np.float32)
    b2 = np.array([4.0], dtype=np.float32)
    nodes = [
        helper.make_node("Concat", ["radar_feature", "camera_feature"], ["x"], axis=1),
        helper.make_node("MatMul", ["x", "W1"], ["h"]),
        helper.make_node("Relu", ["h"], ["hr"]),
        helper.make_node("MatMul", ["hr", "W2"], ["z"]),
        helper.make_node("Add", ["z", "B2"], ["zb"]),
        helper.make_node("Sigmoid", ["zb"], ["score"]),
    ]
    inits = [numpy_helper.from_array(w1, "W1"), numpy_helper.from_array(w2, "W2"), numpy_helper.from_array(b2, "B2")]
    g = helper.make_graph(nodes, "cfd_head", [r, c], [s], inits)
    save(helper.make_model(g, opset_imports=OPSET, producer_name="rcmot-fixtures"), "cfd_head.onnx")


def main():
    os.makedirs(OUT, exist_ok=True)
    const_yolo("yolov5_const", V5_ROWS[None, :, :], [1, 4, 7])
    v8 = np.zeros((1, 6, 4), dtype=np.float32)
    v8[0, 0:4, :] = V5_ROWS[:, 0:4].T
    v8[0, 4:6, :] = V5_ROWS[:, 5:7].T
    const_yolo("yolov8_const", v8, [1, 6, 4])
    const_yolo("yolo_bad_shape", np.arange(7, dtype=np.float32)[None, :], [1, 7])
    e2e_const()
    v8_f16(v8)
    e2e_mean()
    nhwc(v8)
    v8_640_bench()
    image_feature()
    cfd_head()
    with open(os.path.join(OUT, "yolo_fixture.names"), "w") as f:
        f.write("person\ncar\n")
    # Self-check with onnxruntime when available.
    try:
        import onnxruntime as ort

        sess = ort.InferenceSession(os.path.join(OUT, "yolov5_const.onnx"), providers=["CPUExecutionProvider"])
        out = sess.run(None, {"images": np.zeros((1, 3, 64, 64), np.float32)})[0]
        assert np.allclose(out[0], V5_ROWS)
        sess = ort.InferenceSession(os.path.join(OUT, "cfd_head.onnx"), providers=["CPUExecutionProvider"])
        r = np.zeros((2, 128), np.float32)
        c = np.zeros((2, 128), np.float32)
        c[1, :4] = 1.0
        s = sess.run(None, {"radar_feature": r, "camera_feature": c})[0]
        assert np.allclose(s[:, 0], 1 / (1 + np.exp(-np.array([4.0, 0.0]))), atol=1e-6), s
        sess = ort.InferenceSession(os.path.join(OUT, "yolov8_f16.onnx"), providers=["CPUExecutionProvider"])
        out = sess.run(None, {"images": np.zeros((1, 3, 64, 64), np.float16)})[0]
        assert out.dtype == np.float16 and np.allclose(out, v8, atol=1e-3), out
        sess = ort.InferenceSession(os.path.join(OUT, "yolo_e2e_mean.onnx"), providers=["CPUExecutionProvider"])
        x = np.zeros((1, 3, 64, 64), np.float32)
        x[0, 0] = 0.5
        out = sess.run(None, {"images": x})[0]
        assert np.allclose(out, [[[8, 8, 24, 40, 0.5, 0]]]), out
        sess = ort.InferenceSession(os.path.join(OUT, "yolov10_e2e.onnx"), providers=["CPUExecutionProvider"])
        assert sess.get_modelmeta().custom_metadata_map["end2end"] == "True"
        print("onnxruntime self-check ok")
    except ImportError:
        print("onnxruntime not installed: skipped the self-check")


if __name__ == "__main__":
    main()
