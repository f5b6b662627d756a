//! YOLO output decoding, NMS and letterboxing, shared by the radar (RA image) and camera paths.
//!
//! Layouts (one image per batch):
//! - YOLOv5 style `[1, N, 5 + C]`: per candidate `cx, cy, w, h, objectness, p_0 … p_{C−1}`,
//!   score = objectness · max p;
//! - YOLOv8/v11 style `[1, 4 + C, N]`: per candidate (column) `cx, cy, w, h, p_0 … p_{C−1}`,
//!   score = max p;
//! - end-to-end `[1, N, 6]` (YOLOv10, or any ultralytics export with `nms=True`): per row
//!   `x0, y0, x1, y1, score, class`, already suppressed (no NMS here).
//!
//! Outputs may be f32 or f16, inputs f32 or f16. The ultralytics `names` metadata
//! (`{0: 'person', 1: 'bicycle', …}`) is read at load ([`parse_names`]).
//!
//! Boxes are in model-input pixels; [`Letterbox::to_source`] maps them back to the source image.

use crate::Runtime;
use crate::model::{Model, ModelError, ModelOptions};
use crate::pixels::{Element, FrameView, Letterboxer, Resize};
use ort::value::Tensor;
use std::path::Path;

/// Output layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum YoloLayout {
    /// From the output shape (and the class count if known).
    #[default]
    Auto,
    /// `[1, N, 5 + C]`.
    V5,
    /// `[1, 4 + C, N]` (also YOLOv11).
    V8,
    /// `[1, N, 6]`: `x0, y0, x1, y1, score, class` after the model's own NMS (YOLOv10,
    /// `nms=True` exports). Config name `end2end`.
    #[serde(rename = "end2end", alias = "e2e")]
    EndToEnd,
}

/// One decoded box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// `[x0, y0, x1, y1]` in pixels.
    pub bbox: [f32; 4],
    /// Score in [0, 1].
    pub score: f32,
    /// Index of the best class.
    pub class_index: usize,
}

/// Errors of [`decode`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum YoloDecodeError {
    /// The output shape fits neither layout.
    #[error(
        "unexpected YOLO output shape {shape:?}: expected [1, N, 5+C] (YOLOv5), [1, 4+C, N] (YOLOv8/v11) or [1, N, 6] (end-to-end){classes}"
    )]
    Shape {
        /// The shape.
        shape: Vec<usize>,
        /// Class-count note.
        classes: String,
    },
    /// Data length does not match the shape.
    #[error("YOLO output has {len} values, shape {shape:?} needs {need}")]
    Length {
        /// Shape.
        shape: Vec<usize>,
        /// Values.
        len: usize,
        /// Needed.
        need: usize,
    },
}

/// Resolves the layout and returns `(layout, N, C)`.
pub fn resolve_layout(
    shape: &[usize],
    layout: YoloLayout,
    num_classes: Option<usize>,
) -> Result<(YoloLayout, usize, usize), YoloDecodeError> {
    let err = || YoloDecodeError::Shape {
        shape: shape.to_vec(),
        classes: match num_classes {
            Some(c) => format!(" with C = {c} classes"),
            None => String::new(),
        },
    };
    if shape.len() != 3 || shape[0] != 1 {
        return Err(err());
    }
    let (a, b) = (shape[1], shape[2]);
    let v5 = |n: usize, w: usize| {
        (w > 5 && num_classes.is_none_or(|c| c.checked_add(5) == Some(w)))
            .then(|| (YoloLayout::V5, n, w - 5))
    };
    let v8 = |w: usize, n: usize| {
        (w > 4 && num_classes.is_none_or(|c| c.checked_add(4) == Some(w)))
            .then(|| (YoloLayout::V8, n, w - 4))
    };
    let e2e = |n: usize, w: usize| {
        (w == 6).then_some((YoloLayout::EndToEnd, n, num_classes.unwrap_or(0)))
    };
    let r = match layout {
        YoloLayout::V5 => v5(a, b),
        YoloLayout::V8 => v8(a, b),
        YoloLayout::EndToEnd => e2e(a, b),
        YoloLayout::Auto => match num_classes {
            // With a class count: v5 and v8 need their exact widths; `[1, N, 6]` otherwise is
            // end-to-end (a 1-class v5 model is also `[1, N, 6]`: it stays v5, set `layout`).
            Some(_) => v5(a, b).or_else(|| v8(a, b)).or_else(|| e2e(a, b)),
            // Without a class count: candidates outnumber attributes in real models; six
            // attributes per row is the end-to-end layout.
            None => {
                if b == 6 {
                    e2e(a, b)
                } else if b > a {
                    v8(a, b)
                } else {
                    v5(a, b)
                }
            }
        },
    };
    r.ok_or_else(err)
}

/// Decodes candidates with score ≥ `conf_threshold` into `out` (cleared first).
pub fn decode(
    shape: &[usize],
    data: &[f32],
    layout: YoloLayout,
    num_classes: Option<usize>,
    conf_threshold: f32,
    out: &mut Vec<Detection>,
) -> Result<YoloLayout, YoloDecodeError> {
    out.clear();
    let (lay, n, c) = resolve_layout(shape, layout, num_classes)?;
    // Checked: a wrapped product equal to data.len() would index far out of bounds.
    let need = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .unwrap_or(usize::MAX);
    if data.len() != need {
        return Err(YoloDecodeError::Length {
            shape: shape.to_vec(),
            len: data.len(),
            need,
        });
    }
    if lay == YoloLayout::EndToEnd {
        decode_end_to_end(data, n, num_classes, conf_threshold, out);
        return Ok(lay);
    }
    for i in 0..n {
        let at = |k: usize| match lay {
            YoloLayout::V8 => data[k * n + i],
            _ => data[i * (5 + c) + k],
        };
        let first_cls = if lay == YoloLayout::V8 { 4 } else { 5 };
        let obj = if lay == YoloLayout::V8 { 1.0 } else { at(4) };
        let mut best = (0usize, f32::MIN);
        for k in 0..c {
            let p = at(first_cls + k);
            if p > best.1 {
                best = (k, p);
            }
        }
        let score = obj * best.1;
        if score.is_nan() || score < conf_threshold || !score.is_finite() {
            continue;
        }
        let (cx, cy, w, h) = (at(0), at(1), at(2), at(3));
        if !(cx.is_finite() && cy.is_finite() && w.is_finite() && h.is_finite()) {
            continue;
        }
        out.push(Detection {
            bbox: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0],
            score,
            class_index: best.0,
        });
    }
    Ok(lay)
}

/// Largest class index an end-to-end output may give when the class count is unknown.
const MAX_CLASS_INDEX: f32 = 65_535.0;

/// `[N, 6]` rows `x0, y0, x1, y1, score, class`: rows below the threshold (the zero padding of
/// a fixed-size output), with a non-finite value or a class index that is not one are skipped.
fn decode_end_to_end(
    data: &[f32],
    n: usize,
    num_classes: Option<usize>,
    conf_threshold: f32,
    out: &mut Vec<Detection>,
) {
    for row in data.chunks_exact(6).take(n) {
        let score = row[4];
        if !score.is_finite() || score < conf_threshold {
            continue;
        }
        let cls = row[5];
        let max = num_classes.map_or(MAX_CLASS_INDEX, |c| c as f32 - 1.0);
        if !(cls.is_finite() && cls >= 0.0 && cls <= max && cls.fract() == 0.0) {
            continue;
        }
        if !row[..4].iter().all(|v| v.is_finite()) {
            continue;
        }
        out.push(Detection {
            bbox: [row[0], row[1], row[2], row[3]],
            score,
            class_index: cls as usize,
        });
    }
}

/// Why a model's `names` metadata could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`names` metadata at byte {at}: {reason}")]
pub struct NamesError {
    /// Byte offset in the string.
    pub at: usize,
    /// What was expected.
    pub reason: &'static str,
}

/// Parses ultralytics' `names` metadata, a Python dict literal `{0: 'person', 1: 'car'}`
/// (single or double quotes, backslash escapes), into names by class index (indices missing
/// from the dict get an empty name).
pub fn parse_names(text: &str) -> Result<Vec<String>, NamesError> {
    let b = text.as_bytes();
    let mut i = 0usize;
    let err = |at: usize, reason: &'static str| NamesError { at, reason };
    let skip_ws = |i: &mut usize| {
        while *i < b.len() && b[*i].is_ascii_whitespace() {
            *i += 1;
        }
    };
    skip_ws(&mut i);
    if b.get(i) != Some(&b'{') {
        return Err(err(i, "expected `{`"));
    }
    i += 1;
    let mut pairs: Vec<(usize, String)> = Vec::new();
    loop {
        skip_ws(&mut i);
        if b.get(i) == Some(&b'}') {
            i += 1;
            break;
        }
        let start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        let key: usize = text[start..i]
            .parse()
            .map_err(|_| err(start, "expected a class index"))?;
        if key > MAX_CLASS_INDEX as usize {
            return Err(err(start, "class index above 65535"));
        }
        skip_ws(&mut i);
        if b.get(i) != Some(&b':') {
            return Err(err(i, "expected `:`"));
        }
        i += 1;
        skip_ws(&mut i);
        let Some(&q) = b.get(i).filter(|&&c| c == b'\'' || c == b'"') else {
            return Err(err(i, "expected a quoted name"));
        };
        i += 1;
        let mut name = String::new();
        loop {
            let Some(c) = text[i..].chars().next() else {
                return Err(err(i, "unterminated name"));
            };
            i += c.len_utf8();
            if c as u32 == u32::from(q) {
                break;
            }
            if c == '\\' {
                let Some(e) = text[i..].chars().next() else {
                    return Err(err(i, "unterminated escape"));
                };
                i += e.len_utf8();
                name.push(e);
            } else {
                name.push(c);
            }
        }
        pairs.push((key, name));
        skip_ws(&mut i);
        match b.get(i) {
            Some(b',') => i += 1,
            Some(b'}') => {
                i += 1;
                break;
            }
            _ => return Err(err(i, "expected `,` or `}`")),
        }
    }
    skip_ws(&mut i);
    if i != b.len() {
        return Err(err(i, "trailing characters"));
    }
    let n = pairs.iter().map(|(k, _)| k + 1).max().unwrap_or(0);
    let mut names = vec![String::new(); n];
    for (k, v) in pairs {
        names[k] = v;
    }
    Ok(names)
}

/// Largest model input edge (px) a model may declare; the input tensor is allocated from the
/// model's declared shape, so a hostile or broken model must not size it.
pub const MAX_INPUT_EDGE: usize = 8192;

/// `(channels, height, width)` of a YOLO model input of declared shape `shape` (−1 or 0 =
/// dynamic, replaced by `default_edge`): f32 `[1, 1 | 3, H, W]` with `H, W ≤ MAX_INPUT_EDGE`.
pub fn yolo_input_dims(
    shape: &[i64],
    default_edge: usize,
) -> Result<(usize, usize, usize), String> {
    if shape.len() != 4 || !(shape[1] == 1 || shape[1] == 3) || shape[0] > 1 {
        let nhwc = shape.len() == 4 && (shape[3] == 3 || shape[3] == 1);
        return Err(format!(
            "has shape {shape:?}; expected [1, 3 or 1, H, W] (NCHW, f32 or f16){}",
            if nhwc {
                ": this looks like NHWC (channels last); export an NCHW model (ultralytics \
                 `yolo export format=onnx` gives [1, 3, H, W])"
            } else {
                ""
            }
        ));
    }
    let dim = |d: i64| if d > 0 { d as u64 } else { default_edge as u64 };
    let (h, w) = (dim(shape[2]), dim(shape[3]));
    let edge = MAX_INPUT_EDGE as u64;
    if h == 0 || w == 0 || h > edge || w > edge {
        return Err(format!(
            "has shape {shape:?}: H × W = {h} × {w}, each must be in 1..={MAX_INPUT_EDGE}"
        ));
    }
    Ok((shape[1] as usize, h as usize, w as usize))
}

/// Intersection over union.
pub fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let ua = (a[2] - a[0]).max(0.0) * (a[3] - a[1]).max(0.0)
        + (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
        - inter;
    if ua > 0.0 { inter / ua } else { 0.0 }
}

/// Greedy per-class NMS in place: keeps the highest-scoring boxes, drops boxes of the same class
/// overlapping a kept one by more than `iou_threshold`, keeps at most `max_detections`; the
/// result is sorted by descending score.
pub fn nms(dets: &mut Vec<Detection>, iou_threshold: f32, max_detections: usize) {
    dets.sort_unstable_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.class_index.cmp(&b.class_index))
            .then(a.bbox[0].total_cmp(&b.bbox[0]))
    });
    let mut kept = 0usize;
    for i in 0..dets.len() {
        if kept >= max_detections {
            break;
        }
        let d = dets[i];
        let suppressed = dets[..kept]
            .iter()
            .any(|k| k.class_index == d.class_index && iou(&k.bbox, &d.bbox) > iou_threshold);
        if !suppressed {
            dets[kept] = d;
            kept += 1;
        }
    }
    dets.truncate(kept);
}

/// Letterbox geometry: source scaled by `scale` and offset by `(pad_x, pad_y)` in the input.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Letterbox {
    /// Scale source → input.
    pub scale: f32,
    /// Left padding (input px).
    pub pad_x: f32,
    /// Top padding (input px).
    pub pad_y: f32,
}

impl Letterbox {
    /// Geometry for a `src_w × src_h` image into `dst_w × dst_h`, aspect kept, centred.
    pub fn new(src_w: usize, src_h: usize, dst_w: usize, dst_h: usize) -> Self {
        let s = (dst_w as f32 / src_w.max(1) as f32).min(dst_h as f32 / src_h.max(1) as f32);
        let nw = src_w as f32 * s;
        let nh = src_h as f32 * s;
        Self {
            scale: s,
            pad_x: ((dst_w as f32 - nw) / 2.0).floor(),
            pad_y: ((dst_h as f32 - nh) / 2.0).floor(),
        }
    }

    /// Maps a box from input pixels to source pixels.
    pub fn to_source(&self, b: [f32; 4]) -> [f32; 4] {
        let s = if self.scale > 0.0 { self.scale } else { 1.0 };
        [
            (b[0] - self.pad_x) / s,
            (b[1] - self.pad_y) / s,
            (b[2] - self.pad_x) / s,
            (b[3] - self.pad_y) / s,
        ]
    }
}

/// Bilinear sample of an RGB8 image at (u, v) (pixel centres at integer + 0.5), in [0, 1].
pub fn bilinear_rgb8(img: &[u8], w: usize, h: usize, u: f32, v: f32) -> [f32; 3] {
    let x = (u - 0.5).clamp(0.0, (w - 1) as f32);
    let y = (v - 0.5).clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (x as usize, y as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let px = |xx: usize, yy: usize, c: usize| {
        img.get((yy * w + xx) * 3 + c).copied().unwrap_or(0) as f32
    };
    let mut out = [0f32; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let top = px(x0, y0, c) * (1.0 - fx) + px(x1, y0, c) * fx;
        let bot = px(x0, y1, c) * (1.0 - fx) + px(x1, y1, c) * fx;
        *o = (top * (1.0 - fy) + bot * fy) / 255.0;
    }
    out
}

/// YOLO model options.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct YoloOptions {
    /// Session options.
    #[serde(flatten)]
    pub model: ModelOptions,
    /// Output layout (`auto`, `v5`, `v8`, `end2end`).
    pub layout: YoloLayout,
    /// Number of classes, if known (class-name file length); disambiguates the layout. `None`:
    /// the length of the model's `names` metadata when it has one.
    pub num_classes: Option<usize>,
    /// Minimum score.
    pub conf_threshold: f32,
    /// NMS IoU threshold (not used for end-to-end outputs).
    pub iou_threshold: f32,
    /// Maximum boxes after NMS.
    pub max_detections: usize,
    /// Input size used when the model's input H/W are dynamic.
    pub default_input_size: usize,
    /// Sampling of the letterbox (`bilinear`, `nearest`).
    pub resize: Resize,
}

impl Default for YoloOptions {
    fn default() -> Self {
        Self {
            model: ModelOptions::default(),
            layout: YoloLayout::Auto,
            num_classes: None,
            conf_threshold: 0.25,
            iou_threshold: 0.45,
            max_detections: 100,
            default_input_size: 640,
            resize: Resize::Bilinear,
        }
    }
}

/// The model's input tensor, in its element type.
#[derive(Debug)]
enum Input {
    F32(Tensor<f32>),
    F16(Tensor<half::f16>),
}

/// What the ultralytics metadata of a model says (absent keys: `None` / false).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct YoloMetadata {
    /// Class names by index (`names`).
    pub names: Option<Vec<String>>,
    /// The output is end-to-end (`end2end: True`, or `nms: True` in `args`).
    pub end2end: bool,
}

impl YoloMetadata {
    /// Reads `names`, `end2end` and `args` of a model's custom metadata; a `names` entry that
    /// does not parse is logged and ignored (the model still runs, classes by index).
    fn read(model: &Model) -> Self {
        let Ok(meta) = model.session.metadata() else {
            return Self::default();
        };
        let names = meta.custom("names").and_then(|t| match parse_names(&t) {
            Ok(n) => Some(n),
            Err(e) => {
                tracing::warn!(model = %model.path().display(), error = %e, "ignoring the model's names metadata");
                None
            }
        });
        let truthy =
            |v: Option<String>| v.is_some_and(|v| v.trim() == "True" || v.trim() == "true");
        let nms_arg = meta.custom("args").is_some_and(|a| {
            let a = a.replace(' ', "");
            a.contains("'nms':True") || a.contains("\"nms\":true")
        });
        Self {
            names,
            end2end: truthy(meta.custom("end2end")) || nms_arg,
        }
    }
}

/// A YOLO model: one session, a reused `[1, C, H, W]` input tensor (f32 or f16), decode + NMS
/// into a reused list.
#[derive(Debug)]
pub struct YoloModel {
    model: Model,
    opts: YoloOptions,
    input: Input,
    input_name: String,
    output_name: String,
    output_f16: bool,
    channels: usize,
    w: usize,
    h: usize,
    letterbox: Letterbox,
    letterboxer: Letterboxer,
    metadata: YoloMetadata,
    dets: Vec<Detection>,
    shape: Vec<usize>,
    converted: Vec<f32>,
    layout: Option<YoloLayout>,
}

impl YoloModel {
    /// Loads the model and checks its signature (f32 or f16 input `[1, 1|3, H, W]`, one rank-3
    /// f32 or f16 output fitting a layout when its shape is static). The class count is
    /// `opts.num_classes`, else the length of the model's `names` metadata.
    pub fn load(rt: &Runtime, path: &Path, mut opts: YoloOptions) -> Result<Self, ModelError> {
        let model = Model::load(rt, path, &opts.model)?;
        let (Some(inp), Some(outp)) = (model.inputs().first(), model.outputs().first()) else {
            return Err(model.sig("needs an input and an output".into()));
        };
        let dims = if inp.is_f32 || inp.is_f16 {
            yolo_input_dims(&inp.shape, opts.default_input_size)
        } else {
            Err(format!(
                "has shape {:?} and is neither f32 nor f16",
                inp.shape
            ))
        };
        let (channels, h, w) = dims.map_err(|e| model.sig(format!("input `{}` {e}", inp.name)))?;
        if !(outp.is_f32 || outp.is_f16) {
            return Err(model.sig(format!(
                "output `{}` (shape {:?}) is neither f32 nor f16",
                outp.name, outp.shape
            )));
        }
        let metadata = YoloMetadata::read(&model);
        if opts.num_classes.is_none() {
            opts.num_classes = metadata.names.as_ref().map(Vec::len);
        }
        if opts.layout == YoloLayout::Auto && metadata.end2end {
            opts.layout = YoloLayout::EndToEnd;
        }
        let mut layout = None;
        let mut candidates = 1024;
        if outp.shape.iter().all(|&d| d > 0) {
            let shape: Vec<usize> = outp.shape.iter().map(|&d| d as usize).collect();
            let (l, n, _) = resolve_layout(&shape, opts.layout, opts.num_classes)
                .map_err(|e| model.sig(format!("output `{}`: {e}", outp.name)))?;
            layout = Some(l);
            candidates = candidates.max(n.min(1 << 20));
        }
        let n = channels * h * w;
        let input = if inp.is_f16 {
            Input::F16(
                Tensor::from_array((
                    [1usize, channels, h, w],
                    vec![half::f16::ZERO; n].into_boxed_slice(),
                ))
                .map_err(|e| model.err("allocating the input", e))?,
            )
        } else {
            Input::F32(
                Tensor::from_array(([1usize, channels, h, w], vec![0f32; n].into_boxed_slice()))
                    .map_err(|e| model.err("allocating the input", e))?,
            )
        };
        let out_len = crate::model::feature_output_values(&outp.shape).unwrap_or(0);
        Ok(Self {
            input_name: inp.name.clone(),
            output_name: outp.name.clone(),
            output_f16: outp.is_f16,
            converted: Vec::with_capacity(if outp.is_f16 { out_len.min(1 << 24) } else { 0 }),
            model,
            input,
            channels,
            w,
            h,
            letterbox: Letterbox::default(),
            letterboxer: Letterboxer::new(w, h, opts.resize),
            metadata,
            dets: Vec::with_capacity(candidates),
            shape: Vec::with_capacity(4),
            layout,
            opts,
        })
    }

    /// Model input `(width, height)`.
    pub fn input_size(&self) -> (usize, usize) {
        (self.w, self.h)
    }

    /// Input channels (1 or 3).
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// True when the model takes an f16 input.
    pub fn input_is_f16(&self) -> bool {
        matches!(self.input, Input::F16(_))
    }

    /// True when the model gives an f16 output.
    pub fn output_is_f16(&self) -> bool {
        self.output_f16
    }

    /// The letterbox of the last input.
    pub fn letterbox(&self) -> Letterbox {
        self.letterbox
    }

    /// The boxes of the last [`YoloModel::infer`].
    pub fn last_detections(&self) -> &[Detection] {
        &self.dets
    }

    /// The loaded model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The model's ultralytics metadata (`names`, end-to-end).
    pub fn metadata(&self) -> &YoloMetadata {
        &self.metadata
    }

    /// The output layout: resolved at load for a static output shape, else after the first run
    /// (`Auto` until then).
    pub fn layout(&self) -> YoloLayout {
        self.layout.unwrap_or(self.opts.layout)
    }

    /// The options, with the class count and layout completed from the metadata.
    pub fn options(&self) -> &YoloOptions {
        &self.opts
    }

    /// Letterboxes a camera frame into the input, reading its pixels in place (RGB8, BGR8,
    /// GRAY8, NV12, YUYV; bilinear or nearest as configured; pad 114; RGB in [0, 1]; a
    /// 1-channel model gets the mean of R, G, B). Allocates nothing.
    pub fn set_input_frame(&mut self, frame: &FrameView<'_>) {
        let ch = self.channels;
        self.letterbox = match &mut self.input {
            Input::F32(t) => self.letterboxer.run(frame, ch, t.extract_tensor_mut().1),
            Input::F16(t) => self.letterboxer.run(frame, ch, t.extract_tensor_mut().1),
        };
    }

    /// Letterboxes an RGB8 image (`w × h × 3`, row-major) into the input (see
    /// [`YoloModel::set_input_frame`]).
    pub fn set_input_rgb8(&mut self, img: &[u8], w: usize, h: usize) -> Result<(), ModelError> {
        let frame = FrameView::new(img, w, h, w.saturating_mul(3), shm_types::PixelFormat::Rgb8)
            .map_err(|e| self.model.sig(format!("RGB8 image {w}×{h}: {e}")))?;
        self.set_input_frame(&frame);
        Ok(())
    }

    /// Letterboxes a single-channel f32 image (`w × h`, row-major), mapping `[lo, hi]` to
    /// `[0, 1]` (clamped, nearest-neighbour), replicated to every input channel.
    pub fn set_input_gray_f32(
        &mut self,
        img: &[f32],
        w: usize,
        h: usize,
        lo: f32,
        hi: f32,
    ) -> Result<(), ModelError> {
        if w == 0 || h == 0 || img.len() < w.saturating_mul(h) {
            return Err(self.model.sig(format!(
                "image of {} values is too small for {w}×{h}",
                img.len()
            )));
        }
        let lb = Letterbox::new(w, h, self.w, self.h);
        self.letterbox = lb;
        let span = if hi > lo { hi - lo } else { 1.0 };
        let (tw, th, ch) = (self.w, self.h, self.channels);
        let value = |x: usize, y: usize| {
            let sv = (y as f32 + 0.5 - lb.pad_y) / lb.scale;
            let su = (x as f32 + 0.5 - lb.pad_x) / lb.scale;
            if su < 0.0 || sv < 0.0 || su >= w as f32 || sv >= h as f32 {
                0.0
            } else {
                ((img[sv as usize * w + su as usize] - lo) / span).clamp(0.0, 1.0)
            }
        };
        fn fill<T: Element>(
            data: &mut [T],
            tw: usize,
            th: usize,
            ch: usize,
            value: impl Fn(usize, usize) -> f32,
        ) {
            for y in 0..th {
                for x in 0..tw {
                    let v = T::from_f32(value(x, y));
                    for c in 0..ch {
                        data[(c * th + y) * tw + x] = v;
                    }
                }
            }
        }
        match &mut self.input {
            Input::F32(t) => fill(t.extract_tensor_mut().1, tw, th, ch, value),
            Input::F16(t) => fill(t.extract_tensor_mut().1, tw, th, ch, value),
        }
        Ok(())
    }

    /// Runs the session on the current input and drops the outputs: ONNX Runtime's own cost
    /// (time and allocations) without rcmot's decode, for benchmarks and the allocation test.
    pub fn run_only(&mut self) -> Result<(), ModelError> {
        let path = self.model.path().to_path_buf();
        let r = match &self.input {
            Input::F32(t) => self
                .model
                .session
                .run(ort::inputs![self.input_name.as_str() => t]),
            Input::F16(t) => self
                .model
                .session
                .run(ort::inputs![self.input_name.as_str() => t]),
        };
        r.map(drop).map_err(|e| ModelError::Ort {
            model: path,
            what: "run",
            reason: e.to_string(),
        })
    }

    /// Runs the model on the current input; returns the boxes after decode and NMS (none for
    /// end-to-end outputs), in source image pixels (letterbox undone), sorted by descending
    /// score. rcmot's part (f16 conversion into a reused buffer, decode, NMS) allocates nothing
    /// after the first frame.
    pub fn infer(&mut self) -> Result<&[Detection], ModelError> {
        let path = self.model.path().to_path_buf();
        let res = match &self.input {
            Input::F32(t) => self
                .model
                .session
                .run(ort::inputs![self.input_name.as_str() => t]),
            Input::F16(t) => self
                .model
                .session
                .run(ort::inputs![self.input_name.as_str() => t]),
        }
        .map_err(|e| ModelError::Ort {
            model: path.clone(),
            what: "run",
            reason: e.to_string(),
        })?;
        let Some(v) = res.get(&self.output_name) else {
            return Err(ModelError::Signature {
                model: path,
                reason: format!("run returned no output `{}`", self.output_name),
            });
        };
        let read_err = |e: ort::Error| ModelError::Ort {
            model: path.clone(),
            what: "reading the output",
            reason: e.to_string(),
        };
        self.shape.clear();
        let data: &[f32] = if self.output_f16 {
            let (shape, data) = v.try_extract_tensor::<half::f16>().map_err(read_err)?;
            self.shape.extend(shape.iter().map(|&d| d.max(0) as usize));
            self.converted.clear();
            self.converted.extend(data.iter().map(|x| x.to_f32()));
            &self.converted
        } else {
            let (shape, data) = v.try_extract_tensor::<f32>().map_err(read_err)?;
            self.shape.extend(shape.iter().map(|&d| d.max(0) as usize));
            data
        };
        let lay = decode(
            &self.shape,
            data,
            self.layout.unwrap_or(self.opts.layout),
            self.opts.num_classes,
            self.opts.conf_threshold,
            &mut self.dets,
        )
        .map_err(|e| ModelError::Signature {
            model: path,
            reason: format!("output `{}`: {e}", self.output_name),
        })?;
        drop(res);
        self.layout = Some(lay);
        if lay == YoloLayout::EndToEnd {
            // Already suppressed by the model: order and cap only.
            nms(&mut self.dets, f32::INFINITY, self.opts.max_detections);
        } else {
            nms(
                &mut self.dets,
                self.opts.iou_threshold,
                self.opts.max_detections,
            );
        }
        for d in &mut self.dets {
            d.bbox = self.letterbox.to_source(d.bbox);
        }
        Ok(&self.dets)
    }
}

#[cfg(test)]
mod fuzz {
    use super::*;
    use crate::model::{feature_input_dims, feature_output_values};
    use proptest::prelude::*;

    /// Fuzz finding: the length check multiplied the output dimensions without overflow
    /// checks, so `[1, 2^62, 8]` (product wraps to 0) passed with an empty output and the
    /// decoder indexed far out of bounds: a panic on a model's output shape.
    #[test]
    fn a_wrapping_output_shape_is_an_error() {
        let mut out = Vec::new();
        let r = decode(&[1, 1 << 62, 8], &[], YoloLayout::Auto, None, 0.1, &mut out);
        assert!(matches!(r, Err(YoloDecodeError::Length { .. })), "{r:?}");
        let r = decode(&[1, 8, 1 << 62], &[], YoloLayout::V8, None, 0.1, &mut out);
        assert!(r.is_err(), "{r:?}");
        assert!(resolve_layout(&[1, 10, 7], YoloLayout::V5, Some(usize::MAX)).is_err());
    }

    /// A model that declares a huge static input used to size the input tensor from it
    /// (`[1, 3, 2^20, 2^20]`: 12 TiB, an abort).
    #[test]
    fn a_huge_declared_input_is_an_error() {
        let e = yolo_input_dims(&[1, 3, 1 << 20, 1 << 20], 640).unwrap_err();
        assert!(e.contains("8192"), "{e}");
        assert_eq!(yolo_input_dims(&[1, 3, -1, -1], 640), Ok((3, 640, 640)));
        assert_eq!(yolo_input_dims(&[-1, 1, 256, 64], 640), Ok((1, 256, 64)));
        assert!(yolo_input_dims(&[1, 3, 640], 640).is_err());
        assert!(feature_input_dims(&[1, 3, i64::MAX, 2]).is_err());
        assert_eq!(feature_input_dims(&[1, 3, 64, 32]), Ok((64, 32)));
        assert_eq!(feature_output_values(&[1, 128]), Some(128));
        assert_eq!(feature_output_values(&[-1, 128]), Some(128));
        assert_eq!(feature_output_values(&[i64::MAX, i64::MAX]), None);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(3000),
        ))]
        /// Arbitrary shapes (small and huge dimensions), data lengths, class counts and
        /// layouts: decode gives an error or boxes, never a panic; NMS keeps its promises.
        #[test]
        fn decode_and_nms_never_panic(
            shape in proptest::collection::vec(
                prop_oneof![0usize..40, Just(1usize << 62), Just(usize::MAX), any::<usize>()], 0..5),
            extra in 0usize..3,
            classes in proptest::option::of(prop_oneof![0usize..40, Just(usize::MAX)]),
            layout in prop_oneof![Just(YoloLayout::Auto), Just(YoloLayout::V5), Just(YoloLayout::V8)],
            fill in prop_oneof![Just(f32::NAN), Just(f32::INFINITY), -2.0f32..2.0],
            iou_t in -1.0f32..2.0,
            max_det in 0usize..20,
        ) {
            let need = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).unwrap_or(usize::MAX);
            let len = if need <= 4096 { need + extra / 2 } else { extra };
            let data: Vec<f32> = (0..len).map(|i| if i % 7 == 3 { fill } else { (i % 13) as f32 * 0.1 }).collect();
            let mut out = Vec::new();
            if decode(&shape, &data, layout, classes, 0.2, &mut out).is_ok() {
                prop_assert!(out.iter().all(|d| d.score.is_finite() && d.score >= 0.2));
                nms(&mut out, iou_t, max_det);
                prop_assert!(out.len() <= max_det);
                prop_assert!(out.windows(2).all(|w| w[0].score >= w[1].score));
            } else {
                prop_assert!(out.is_empty());
            }
        }

        /// Arbitrary declared input/output shapes (ONNX metadata): dimensions or an error,
        /// never a size beyond the documented bound.
        #[test]
        fn declared_shapes_are_bounded(
            shape in proptest::collection::vec(any::<i64>(), 0..6),
            small in proptest::collection::vec(-2i64..10_000, 0..6),
            default_edge in 0usize..20_000,
        ) {
            for s in [&shape, &small] {
                if let Ok((c, h, w)) = yolo_input_dims(s, default_edge) {
                    prop_assert!(c == 1 || c == 3);
                    prop_assert!(h >= 1 && w >= 1 && h <= MAX_INPUT_EDGE && w <= MAX_INPUT_EDGE);
                }
                if let Ok((h, w)) = feature_input_dims(s) {
                    prop_assert!(h <= MAX_INPUT_EDGE && w <= MAX_INPUT_EDGE);
                }
                let _ = feature_output_values(s);
            }
        }

        /// Letterbox geometry for any source and model sizes is finite where the sizes are.
        #[test]
        fn letterbox_is_finite(sw in 0usize..100_000, sh in 0usize..100_000, dw in 1usize..9000, dh in 1usize..9000) {
            let l = Letterbox::new(sw, sh, dw, dh);
            prop_assert!(l.scale.is_finite() && l.pad_x.is_finite() && l.pad_y.is_finite());
            let b = l.to_source([0.0, 0.0, dw as f32, dh as f32]);
            prop_assert!(b.iter().all(|x| x.is_finite()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v5_data() -> (Vec<usize>, Vec<f32>) {
        // N = 4 candidates, C = 2.
        let rows = [
            [20.0, 20.0, 10.0, 10.0, 0.9, 0.1, 0.8], // A: class 1, 0.72
            [21.0, 20.0, 10.0, 10.0, 0.8, 0.1, 0.7], // overlaps A, class 1, 0.56 → suppressed
            [21.0, 20.0, 10.0, 10.0, 0.8, 0.7, 0.1], // overlaps A, class 0, 0.56 → kept (other class)
            [50.0, 40.0, 8.0, 12.0, 0.1, 0.9, 0.1],  // 0.09 < 0.25 → dropped
        ];
        (vec![1, 4, 7], rows.iter().flatten().copied().collect())
    }

    #[test]
    fn decodes_v5_and_nms() {
        let (shape, data) = v5_data();
        let mut out = Vec::new();
        let lay = decode(&shape, &data, YoloLayout::Auto, Some(2), 0.25, &mut out).unwrap();
        assert_eq!(lay, YoloLayout::V5);
        assert_eq!(out.len(), 3);
        nms(&mut out, 0.45, 100);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].class_index, 1);
        assert!((out[0].score - 0.72).abs() < 1e-6);
        assert_eq!(out[0].bbox, [15.0, 15.0, 25.0, 25.0]);
        assert_eq!(out[1].class_index, 0);
    }

    #[test]
    fn decodes_v8_transposed() {
        let (_, v5) = v5_data();
        // v8: [1, 4 + C, N], no objectness: use class probs directly.
        let n = 4;
        let mut data = vec![0f32; 6 * n];
        for i in 0..n {
            let r = &v5[i * 7..i * 7 + 7];
            for k in 0..4 {
                data[k * n + i] = r[k];
            }
            data[4 * n + i] = r[5];
            data[5 * n + i] = r[6];
        }
        let mut out = Vec::new();
        let lay = decode(&[1, 6, 4], &data, YoloLayout::Auto, Some(2), 0.25, &mut out).unwrap();
        assert_eq!(lay, YoloLayout::V8);
        nms(&mut out, 0.45, 100);
        // A (0.8 class 1), C (0.7 class 0), D (0.9 class 0 at 50,40).
        assert_eq!(out.len(), 3);
        assert!((out[0].score - 0.9).abs() < 1e-6);
        assert_eq!(out[0].bbox, [46.0, 34.0, 54.0, 46.0]);
    }

    #[test]
    fn bad_shapes_are_errors() {
        let mut out = Vec::new();
        let e = decode(&[1, 7], &[0.0; 7], YoloLayout::Auto, None, 0.1, &mut out).unwrap_err();
        assert!(e.to_string().contains("[1, 7]"), "{e}");
        let e = decode(
            &[1, 4, 9],
            &[0.0; 36],
            YoloLayout::Auto,
            Some(2),
            0.1,
            &mut out,
        )
        .unwrap_err();
        assert!(matches!(e, YoloDecodeError::Shape { .. }));
        let e = decode(&[1, 4, 7], &[0.0; 10], YoloLayout::V5, None, 0.1, &mut out).unwrap_err();
        assert!(matches!(e, YoloDecodeError::Length { .. }));
    }

    #[test]
    fn decodes_end_to_end_rows_without_nms() {
        // [1, 4, 6]: two overlapping boxes of one class (both kept: the model already
        // suppressed), one padding row (score 0), one with a non-integer class (skipped).
        let data = [
            10.0, 20.0, 30.0, 60.0, 0.9, 2.0, //
            12.0, 20.0, 32.0, 60.0, 0.8, 2.0, //
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, //
            1.0, 1.0, 2.0, 2.0, 0.9, 1.5,
        ];
        let mut out = Vec::new();
        let lay = decode(&[1, 4, 6], &data, YoloLayout::Auto, None, 0.25, &mut out).unwrap();
        assert_eq!(lay, YoloLayout::EndToEnd);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].bbox, [10.0, 20.0, 30.0, 60.0]);
        assert_eq!((out[0].class_index, out[0].score), (2, 0.9));
        assert_eq!(out[1].bbox, [12.0, 20.0, 32.0, 60.0]);
        // With 80 classes `[1, N, 6]` can only be end-to-end; with 1 class it is v5 unless
        // the layout says end2end; class 2 of a 2-class model is out of range.
        assert_eq!(
            resolve_layout(&[1, 300, 6], YoloLayout::Auto, Some(80)).unwrap(),
            (YoloLayout::EndToEnd, 300, 80)
        );
        assert_eq!(
            resolve_layout(&[1, 300, 6], YoloLayout::Auto, Some(1))
                .unwrap()
                .0,
            YoloLayout::V5
        );
        assert_eq!(
            resolve_layout(&[1, 300, 6], YoloLayout::EndToEnd, Some(1))
                .unwrap()
                .0,
            YoloLayout::EndToEnd
        );
        decode(
            &[1, 4, 6],
            &data,
            YoloLayout::EndToEnd,
            Some(2),
            0.25,
            &mut out,
        )
        .unwrap();
        assert!(out.is_empty(), "{out:?}");
        assert!(resolve_layout(&[1, 300, 7], YoloLayout::EndToEnd, None).is_err());
    }

    #[test]
    fn parses_ultralytics_names() {
        let n =
            parse_names("{0: 'person', 1: 'bicycle', 2: \"traffic light\", 4: 'it\\'s'}").unwrap();
        assert_eq!(n, ["person", "bicycle", "traffic light", "", "it's"]);
        assert_eq!(parse_names("{}").unwrap(), Vec::<String>::new());
        assert_eq!(parse_names(" {0:'a',} ").unwrap(), ["a"]);
        for bad in [
            "[0, 1]",
            "{0: person}",
            "{a: 'x'}",
            "{0: 'x'",
            "{0: 'x'} y",
            "{99999999: 'x'}",
        ] {
            assert!(parse_names(bad).is_err(), "{bad}");
        }
        let e = parse_names("{0: 'a' 1: 'b'}").unwrap_err();
        assert_eq!(e.at, 8, "{e}");
    }

    #[test]
    fn letterbox_round_trip() {
        let lb = Letterbox::new(1280, 720, 640, 640);
        assert_eq!(lb.scale, 0.5);
        assert_eq!(lb.pad_y, 140.0);
        let b = lb.to_source([10.0, 150.0, 20.0, 160.0]);
        assert_eq!(b, [20.0, 20.0, 40.0, 40.0]);
    }
}
