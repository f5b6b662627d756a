//! The shipped camera detector (`models/camera_detector.onnx`, see its model card
//! `models/camera_detector.md`) on frames it has never seen: the simulator's renderer
//! (`rcmot_render`) draws seed 121 of four scenario presets — not a training seed (1000+), not a
//! tuning seed (1–10), not one of the model card's evaluation seeds (101–120) — and rcmot's own
//! pixel path (`PixelDetector`: letterbox from the frame bytes, ONNX Runtime, decode, per-class
//! NMS, class mapping from the model's `names` metadata) detects on them at the pixel
//! pipeline's threshold (`configs/demo.toml`).
//!
//! Scored as the model card's numbers are (tools/train/camera_detector.py): IoU ≥ 0.5 with the
//! renderer's label of the same class, greedy by score; ground truth counts when its box is
//! ≥ 24 px tall and ≥ 50 % visible; smaller or occluded objects are ignore regions (a detection
//! on one, or a detection shorter than 24 px that matches nothing, counts neither way). The
//! floors sit well under what the model measures (printed with `--nocapture`), so a broken
//! model, letterbox or decode fails and a good model does not flake; the test is deterministic
//! (renderer and model both are).
//!
//! Needs ONNX Runtime (`ORT_DYLIB_PATH` or `.venv`, as tools/test.sh sets up): skipped with a
//! note without it, a failure when `CI` or `RCMOT_REQUIRE_ORT` is set.

mod ort_support;

use rcmot_camera_detect::pixels::{PixelDetector, PixelDetectorConfig};
use rcmot_render::{RenderOptions, Renderer, Weather};
use rcmot_sim::Scenario;
use shm_types::{CameraDetections, CameraFrameHeader, FrameHeader, ObjectClass, PixelFormat};

/// The held-out seed.
const SEED: u64 = 121;
/// Every this many camera frames (30 s scenarios at 30 Hz: 20 frames per preset).
const FRAME_STEP: u64 = 45;
/// The score threshold of `configs/demo.toml`.
const CONF_THRESHOLD: f32 = 0.45;
const MIN_HEIGHT_PX: f32 = 24.0;
const MIN_VISIBLE: f32 = 0.5;
/// Floors (measured values in the model card and printed by this test).
const RECALL_FLOOR: f64 = 0.8;
const PRECISION_FLOOR: f64 = 0.8;
/// Per preset, so one scene cannot carry the rest.
const PRESET_RECALL_FLOOR: f64 = 0.6;

fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: [f32; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    inter / (area(a) + area(b) - inter).max(1e-9)
}

/// Counts of one frame or a sum of frames.
#[derive(Debug, Default, Clone, Copy)]
struct Score {
    gt: u64,
    tp: u64,
    fp: u64,
}

impl Score {
    fn add(&mut self, o: Score) {
        self.gt += o.gt;
        self.tp += o.tp;
        self.fp += o.fp;
    }
    fn recall(&self) -> f64 {
        self.tp as f64 / self.gt.max(1) as f64
    }
    fn precision(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fp).max(1) as f64
    }
}

/// Matches detections (greedy by score) to the labels `(class, box, visible)`.
fn score_frame(dets: &CameraDetections, labels: &[(ObjectClass, [f32; 4], f32)]) -> Score {
    let care =
        |l: &(ObjectClass, [f32; 4], f32)| l.1[3] - l.1[1] >= MIN_HEIGHT_PX && l.2 >= MIN_VISIBLE;
    let mut s = Score {
        gt: labels.iter().filter(|l| care(l)).count() as u64,
        ..Score::default()
    };
    let mut order: Vec<_> = dets.as_slice().iter().collect();
    order.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
    let mut used = vec![false; labels.len()];
    for d in order {
        let class = ObjectClass::from_u8(d.class);
        let b = [d.u0, d.v0, d.u1, d.v1];
        let best = labels
            .iter()
            .enumerate()
            .filter(|(j, l)| !used[*j] && l.0 == class && care(l))
            .map(|(j, l)| (j, iou(b, l.1)))
            .filter(|(_, v)| *v >= 0.5)
            .max_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((j, _)) = best {
            used[j] = true;
            s.tp += 1;
        } else {
            let on_ignored = labels
                .iter()
                .any(|l| l.0 == class && !care(l) && iou(b, l.1) >= 0.5);
            if !on_ignored && b[3] - b[1] >= MIN_HEIGHT_PX {
                s.fp += 1;
            }
        }
    }
    s
}

#[test]
fn shipped_camera_detector_finds_objects_on_unseen_rendered_frames() {
    if !ort_support::ort_available() {
        return;
    }
    let model =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/camera_detector.onnx");
    let cfg = PixelDetectorConfig {
        conf_threshold: CONF_THRESHOLD,
        ..PixelDetectorConfig::for_model(model)
    };
    let mut det = PixelDetector::load(&cfg).expect("loading the shipped camera detector");
    assert_eq!(
        det.yolo().input_size(),
        (320, 256),
        "model card: input 320×256"
    );
    let names = det.yolo().metadata().names.clone().expect("names metadata");
    assert_eq!(names, ["person", "bicycle", "car", "truck"]);

    let cases = [
        ("campus-street", None),
        ("controlled-2", None),
        ("urban-intersection", None), // rain, the preset's weather
        ("campus-street", Some(Weather::Night)),
    ];
    let mut out = Box::new(CameraDetections::EMPTY);
    let mut total = Score::default();
    let mut per_class = [Score::default(); 7];
    for (preset, weather) in cases {
        let scenario = Scenario::load(preset).expect("preset");
        let mut r = Renderer::new(
            &scenario,
            SEED,
            RenderOptions {
                weather,
                noiseless: false,
            },
        );
        let (w, h) = r.image_size();
        let mut rgb = vec![0u8; 3 * (w * h) as usize];
        let mut preset_score = Score::default();
        for k in (0..r.num_frames()).step_by(FRAME_STEP as usize) {
            if r.in_outage(k) {
                continue;
            }
            r.render(k, &mut rgb, 3 * w as usize).expect("render");
            let labels: Vec<_> = r
                .labels()
                .iter()
                .map(|l| (l.class, l.box_px, l.visible))
                .collect();
            let hdr = CameraFrameHeader::packed(
                FrameHeader {
                    seq: k,
                    ..FrameHeader::default()
                },
                w,
                h,
                PixelFormat::Rgb8,
            );
            det.detect(&hdr, &rgb, &mut out).expect("detect");
            assert_eq!(out.frame.seq, k);
            let s = score_frame(&out, &labels);
            preset_score.add(s);
            for c in ObjectClass::KNOWN {
                let only = |l: &&(ObjectClass, [f32; 4], f32)| l.0 == c;
                let lc: Vec<_> = labels.iter().filter(only).copied().collect();
                let mut dc = CameraDetections::EMPTY;
                for d in out
                    .as_slice()
                    .iter()
                    .filter(|d| ObjectClass::from_u8(d.class) == c)
                {
                    dc.push(*d);
                }
                per_class[c as usize].add(score_frame(&dc, &lc));
            }
        }
        let wname = weather
            .unwrap_or_else(|| Weather::for_scenario(preset))
            .name();
        println!(
            "{preset} ({wname}) seed {SEED}: {} objects >= 24 px, recall {:.3}, precision {:.3}",
            preset_score.gt,
            preset_score.recall(),
            preset_score.precision()
        );
        assert!(preset_score.gt > 0, "{preset}: no evaluated objects");
        assert!(
            preset_score.recall() >= PRESET_RECALL_FLOOR,
            "{preset} ({wname}): recall {:.3} < {PRESET_RECALL_FLOOR}",
            preset_score.recall()
        );
        total.add(preset_score);
    }
    for c in ObjectClass::KNOWN {
        let s = per_class[c as usize];
        if s.gt + s.fp > 0 {
            println!(
                "  {}: {} objects, recall {:.3}, precision {:.3}",
                c.name(),
                s.gt,
                s.recall(),
                s.precision()
            );
        }
    }
    println!(
        "all: {} objects, {} detected, {} false positives: recall {:.3}, precision {:.3}",
        total.gt,
        total.tp,
        total.fp,
        total.recall(),
        total.precision()
    );
    assert!(total.gt >= 100, "too few evaluated objects: {}", total.gt);
    assert!(
        total.recall() >= RECALL_FLOOR,
        "recall {:.3} < {RECALL_FLOOR}",
        total.recall()
    );
    assert!(
        total.precision() >= PRECISION_FLOOR,
        "precision {:.3} < {PRECISION_FLOOR}",
        total.precision()
    );
    // Persons are the most frequent class and the smallest boxes: they must be found too.
    let person = per_class[ObjectClass::Person as usize];
    assert!(
        person.recall() >= RECALL_FLOOR,
        "person recall {:.3} < {RECALL_FLOOR}",
        person.recall()
    );
}
