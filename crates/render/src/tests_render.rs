//! Renderer tests: determinism, pixels inside the ground-truth boxes, occlusion, objects behind
//! the camera and at the image edge.

use super::*;

fn scenario(objects: &str) -> Scenario {
    let text = format!("name = \"t\"\nduration_s = 2.0\n[camera]\npitch_deg = 0.0\n{objects}");
    Scenario::parse(&text, "test").unwrap()
}

fn person(id: u32, x: f64, y: f64) -> String {
    format!(
        "[[objects]]\nid = {id}\nclass = \"person\"\nwaypoints = [[0.0, {x}, {y}]]\nheading_deg = 0.0\n"
    )
}

fn car(id: u32, x: f64, y: f64, heading: f64) -> String {
    format!(
        "[[objects]]\nid = {id}\nclass = \"car\"\nwaypoints = [[0.0, {x}, {y}]]\nheading_deg = {heading}\n"
    )
}

fn render(s: &Scenario, seed: u64, frame: u64, noiseless: bool) -> (Vec<u8>, Vec<ObjectLabel>) {
    let mut r = Renderer::new(
        s,
        seed,
        RenderOptions {
            weather: None,
            noiseless,
        },
    );
    let (w, h) = r.image_size();
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    r.render(frame, &mut rgb, 3 * w as usize).unwrap();
    (rgb, r.labels().to_vec())
}

#[test]
fn frames_are_deterministic_per_scenario_seed_and_index() {
    let s = Scenario::load("campus-street").unwrap();
    let (a, la) = render(&s, 5, 40, false);
    let (b, lb) = render(&s, 5, 40, false);
    assert!(a == b && la == lb);
    let (c, _) = render(&s, 6, 40, false);
    assert!(a != c, "another seed draws other noise");
    let (d, _) = render(&s, 5, 41, false);
    assert!(a != d);
    // Rendering other frames in between changes nothing (no state carried between frames).
    let mut r = Renderer::new(&s, 5, RenderOptions::default());
    let mut rgb = vec![0u8; a.len()];
    r.render(7, &mut rgb, 1920).unwrap();
    r.render(40, &mut rgb, 1920).unwrap();
    assert!(rgb == a);
}

#[test]
fn gt_boxes_are_the_object_boxes_and_hold_the_object_pixels() {
    let objs = format!("{}{}", person(1, -1.5, 8.0), car(2, 3.0, 14.0, 90.0));
    let s = scenario(&objs);
    let (img, labels) = render(&s, 1, 0, true);
    let mut empty = s.clone();
    empty.objects.clear();
    let (bg, none) = render(&empty, 1, 0, true);
    assert!(none.is_empty());
    assert_eq!(labels.len(), 2, "{labels:?}");
    let cam = PinholeCamera::from_scenario(&s, 0.0);
    let mut states = Vec::new();
    World::new(&s).states_at(0.0, &mut states);
    for (l, st) in labels.iter().zip(&states) {
        assert_eq!(l.id, st.id);
        let b = cam.object_box(st).unwrap();
        for k in 0..4 {
            assert!(
                (f64::from(l.box_px[k]) - b[k]).abs() < 1e-3,
                "{l:?} vs {b:?}"
            );
        }
        assert!(l.visible > 0.9, "{l:?}");
        // Inside the box most pixels changed; a band around it did not.
        let [u0, v0, u1, v1] = l.box_px.map(|x| x as usize);
        let (mut inside, mut changed) = (0, 0);
        for v in v0..v1 {
            for u in u0..u1 {
                let i = 3 * (v * 640 + u);
                inside += 1;
                if img[i..i + 3] != bg[i..i + 3] {
                    changed += 1;
                }
            }
        }
        assert!(
            changed * 10 > inside * 6,
            "{changed}/{inside} pixels of {l:?} differ"
        );
        for u in [u0.saturating_sub(3), (u1 + 2).min(639)] {
            let i = 3 * (((v0 + v1) / 2) * 640 + u);
            assert_eq!(img[i..i + 3], bg[i..i + 3], "pixel outside {l:?} at u {u}");
        }
    }
}

#[test]
fn nearer_objects_occlude_farther_ones() {
    // A person 6 m ahead in front of a car 15 m ahead, on the same line of sight.
    let s = scenario(&format!(
        "{}{}",
        person(1, 0.0, 6.0),
        car(2, 0.0, 15.0, 90.0)
    ));
    let (_, labels) = render(&s, 1, 0, true);
    let near = labels.iter().find(|l| l.id == 1).unwrap();
    let far = labels.iter().find(|l| l.id == 2).unwrap();
    assert!(near.visible > 0.95, "{near:?}");
    assert!(far.visible < 0.9 && far.visible > 0.2, "{far:?}");
    // Alone, the car is fully visible.
    let (_, alone) = render(&scenario(&car(2, 0.0, 15.0, 90.0)), 1, 0, true);
    assert!(alone[0].visible > 0.95, "{alone:?}");
}

#[test]
fn objects_behind_beside_and_at_the_edge_do_not_panic() {
    let objs = [
        person(1, 0.0, -4.0),     // behind the camera
        car(2, 1.5, 0.2, 0.0),    // straddling the camera plane
        person(3, -3.6, 6.0),     // at the left edge
        car(4, 30.0, 10.0, 30.0), // outside the field of view
        person(5, 0.0, 0.3),      // right in front of the lens
    ]
    .concat();
    let s = scenario(&objs);
    for w in Weather::ALL {
        let mut r = Renderer::new(
            &s,
            1,
            RenderOptions {
                weather: Some(w),
                noiseless: false,
            },
        );
        let mut rgb = vec![0u8; 640 * 480 * 3];
        r.render(0, &mut rgb, 1920).unwrap();
        for l in r.labels() {
            assert!(l.id != 1 && l.id != 4, "{l:?}");
            let [u0, v0, u1, v1] = l.box_px;
            assert!(
                0.0 <= u0 && u0 <= u1 && u1 <= 640.0 && 0.0 <= v0 && v0 <= v1 && v1 <= 480.0,
                "{l:?}"
            );
            assert!(l.visible > 0.0 && l.visible <= 1.0);
        }
    }
    // Alone, the person at the left edge is labelled with its box cut at the edge.
    let (_, edge) = render(&scenario(&person(3, -3.6, 6.0)), 1, 0, true);
    assert_eq!(edge.len(), 1, "{edge:?}");
    assert_eq!(edge[0].box_px[0], 0.0);
    assert!(edge[0].visible < 0.99, "{edge:?}");
}

#[test]
fn buffer_and_stride_errors_are_reported() {
    let s = scenario("");
    let mut r = Renderer::new(&s, 1, RenderOptions::default());
    let mut small = vec![0u8; 100];
    assert!(matches!(
        r.render(0, &mut small, 1920),
        Err(RenderError::BufferTooSmall { .. })
    ));
    assert!(matches!(
        r.render(0, &mut small, 10),
        Err(RenderError::StrideTooSmall { .. })
    ));
    // A wider stride leaves the bytes between rows alone.
    let mut wide = vec![7u8; 2000 * 480];
    r.render(0, &mut wide, 2000).unwrap();
    assert!(wide[1920..2000].iter().all(|&b| b == 7));
}

#[test]
fn weather_variants_change_the_image() {
    let s = Scenario::load("urban-intersection").unwrap();
    let mean = |w| {
        let mut r = Renderer::new(
            &s,
            1,
            RenderOptions {
                weather: Some(w),
                noiseless: true,
            },
        );
        let mut rgb = vec![0u8; 640 * 480 * 3];
        r.render(100, &mut rgb, 1920).unwrap();
        rgb.iter().map(|&b| f64::from(b)).sum::<f64>() / rgb.len() as f64
    };
    let (clear, rain, night) = (
        mean(Weather::Clear),
        mean(Weather::Rain),
        mean(Weather::Night),
    );
    assert!(night < 0.5 * clear, "night {night} clear {clear}");
    assert!((rain - clear).abs() > 3.0, "rain {rain} clear {clear}");
}
