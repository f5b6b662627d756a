//! The built-in crop descriptor (camera feature slots 72..128, `rcmot_camera_detect::crop`) on
//! rendered frames: does it tell objects apart by what their pixels look like?
//!
//! Seed 122 (used by no other test or tuning), three presets. For every pair of frames 30 apart
//! (1 s: pose, scale and light have changed), every object seen well in both (box ≥ 24 px high, ≥ 70 % visible) is looked up among
//! the other frame's objects **of the same class** by descriptor similarity alone (no position,
//! no box size: only slots 72..128, on ground-truth boxes so that the detector plays no part).
//! Measured (2026-12-24): top-1 re-identification 0.995 over 552 queries against 0.271 by
//! chance (3 s apart: 0.994 over 483). Floors are set well under that: 0.7, and twice the
//! chance rate (a descriptor of constant or random values scores about the chance rate).

use rcmot_camera_detect::crop::{LEN, crop_descriptor, similarity};
use rcmot_onnx::FrameView;
use rcmot_render::{RenderOptions, Renderer};
use rcmot_sim::Scenario;
use shm_types::PixelFormat;

const SEED: u64 = 122;
const GAP: u64 = 30;
const STEP: u64 = 15;

struct Seen {
    id: u32,
    class: shm_types::ObjectClass,
    d: [f32; LEN],
}

fn descriptors(r: &mut Renderer, k: u64, rgb: &mut [u8], w: u32, h: u32) -> Vec<Seen> {
    r.render(k, rgb, 3 * w as usize).expect("render");
    let view = FrameView::new(
        rgb,
        w as usize,
        h as usize,
        3 * w as usize,
        PixelFormat::Rgb8,
    )
    .unwrap();
    r.labels()
        .iter()
        .filter(|l| l.box_px[3] - l.box_px[1] >= 24.0 && l.visible >= 0.7)
        .map(|l| {
            let mut d = [0f32; LEN];
            crop_descriptor(&view, l.box_px, &mut d);
            Seen {
                id: l.id,
                class: l.class,
                d,
            }
        })
        .collect()
}

#[test]
fn crop_descriptor_re_identifies_objects_of_the_same_class_across_frames() {
    let (mut queries, mut correct, mut chance) = (0u64, 0u64, 0f64);
    for preset in ["campus-street", "controlled-2", "urban-intersection"] {
        let scenario = Scenario::load(preset).expect("preset");
        let mut r = Renderer::new(&scenario, SEED, RenderOptions::default());
        let (w, h) = r.image_size();
        let mut rgb = vec![0u8; 3 * (w * h) as usize];
        let mut k = 0;
        while k + GAP < r.num_frames() {
            if r.in_outage(k) || r.in_outage(k + GAP) {
                k += STEP;
                continue;
            }
            let a = descriptors(&mut r, k, &mut rgb, w, h);
            let b = descriptors(&mut r, k + GAP, &mut rgb, w, h);
            for q in &a {
                let candidates: Vec<&Seen> = b.iter().filter(|c| c.class == q.class).collect();
                // Only queries with a true match and at least one impostor say anything.
                if candidates.len() < 2 || !candidates.iter().any(|c| c.id == q.id) {
                    continue;
                }
                let best = candidates
                    .iter()
                    .max_by(|x, y| similarity(&q.d, &x.d).total_cmp(&similarity(&q.d, &y.d)))
                    .unwrap();
                queries += 1;
                correct += u64::from(best.id == q.id);
                chance += 1.0 / candidates.len() as f64;
            }
            k += STEP;
        }
    }
    let top1 = correct as f64 / queries.max(1) as f64;
    let chance = chance / queries.max(1) as f64;
    eprintln!("crop descriptor: top-1 {top1:.3} over {queries} queries, chance {chance:.3}");
    assert!(queries >= 200, "too few same-class queries ({queries})");
    assert!(
        top1 >= 0.7 && top1 >= 2.0 * chance,
        "top-1 re-identification {top1:.3} (chance {chance:.3})"
    );
}
