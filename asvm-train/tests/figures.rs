//! The figures (issue #17, item 8): SVG output that parses as XML and carries its labels as
//! text, legends that list only what is drawn, text that the embedded font renders, PNGs of the
//! stated size, figures replaced whole (never written in place), the robot's events, and
//! `--format svg` on the command line.

use std::path::Path;

use asvm_core::profile::Standard;
use asvm_core::{BaseDs, Centre, Class};
use asvm_train::analysis::figure::renders;
use asvm_train::analysis::gridsearch::{FlowScore, FoldResult, GridSearch, Summary};
use asvm_train::analysis::plot::{plot_3d, plot_flow_2d, plot_gridsearch, plot_planes, Overlay};
use asvm_train::analysis::{simulate, CoreField, SimOptions};
use asvm_train::data::{ClassData, Dataset, Demo};

/// Two classes with attractors at (±1, 0), precision 1 (σ = 1/√2) and α support vectors only
/// (β = 0).
fn two_class() -> CoreField<f64, 2> {
    let mut m: Box<Standard<f64, 2>> = Standard::boxed();
    (m.epsilon, m.fade_radius) = (0.05, 0.05);
    for (label, x) in [("left", -1.0), ("right", 1.0)] {
        let base = BaseDs::linear([[-1.0, 0.0], [0.0, -1.0]], [[1.0, 0.0], [0.0, 1.0]]).unwrap();
        let mut c = Class::new(label, [x, 0.0], 1.0, 0.0, [0.0, 0.0], base).unwrap();
        c.set_centres(&[Centre::new([x, 0.0], 1.0, 0.0, [1.0, 0.0]), Centre::new([x, 0.8], 0.5, 0.0, [1.0, 0.0])])
            .unwrap();
        m.push_class(c).unwrap();
    }
    m.validate().unwrap();
    CoreField(m)
}

fn demos() -> Dataset {
    let demo = |x0: f64, x1: f64| {
        let positions: Vec<Vec<f64>> = (0..20).map(|k| vec![x0 + (x1 - x0) * k as f64 / 19.0, 0.5]).collect();
        let velocities = vec![vec![x1 - x0, 0.0]; 20];
        Demo { name: "d".into(), positions, velocities, lines: vec![] }
    };
    Dataset {
        dim: 2,
        classes: vec![
            ClassData { label: "left".into(), demos: vec![demo(-2.0, -1.0)] },
            ClassData { label: "right".into(), demos: vec![demo(2.0, 1.0)] },
        ],
    }
}

fn texts(svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).unwrap_or_else(|e| panic!("the SVG does not parse: {e}"));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants().filter(|n| n.has_tag_name("text")).map(|n| n.text().unwrap_or("").to_string()).collect()
}

#[test]
fn flow_svg_parses_and_labels_its_regions_and_only_what_it_draws() {
    let f = two_class();
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("flow.svg");
    let data = demos();
    let ov = Overlay { data: Some(&data), c: Some(10.0), ..Overlay::default() };
    plot_flow_2d(&f, &[-3.0, -2.0], &[3.0, 2.0], &ov, &p, "two classes").unwrap();
    let svg = std::fs::read_to_string(&p).unwrap();
    let t = texts(&svg);
    // Each region carries its class label as a text of its own.
    assert!(t.iter().any(|s| s == "left") && t.iter().any(|s| s == "right"), "{t:?}");
    assert!(t.iter().any(|s| s.contains("σ = 0.7071") && s.contains("C = 10")), "{t:?}");
    // Drawn: borders, streamlines, demonstrations, α SVs, attractors. Not drawn: β SVs, spurious.
    for want in ["region border", "streamlines", "demonstrations of class left", "α support vectors", "attractors"] {
        assert!(t.iter().any(|s| s.contains(want)), "no legend entry '{want}' in {t:?}");
    }
    assert!(!t.iter().any(|s| s.contains("β support") || s.contains("spurious")), "{t:?}");
    // The border of the two regions is one smooth line: a polyline along x = 0.
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let lines: Vec<_> = doc.descendants().filter(|n| n.has_tag_name("polyline")).collect();
    assert!(lines.len() > 20, "{} polylines", lines.len());
    // Every text is drawable with the embedded font.
    assert!(t.iter().all(|s| renders(s)), "{t:?}");
}

#[test]
fn png_is_the_stated_size_and_replaces_the_old_file_whole() {
    let f = two_class();
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("flow.png");
    std::fs::write(&p, b"old figure").unwrap();
    // A hard link to the old file keeps its contents only if the figure is renamed into place.
    let keep = d.path().join("keep");
    std::fs::hard_link(&p, &keep).unwrap();
    plot_flow_2d(&f, &[-3.0, -2.0], &[3.0, 2.0], &Overlay::default(), &p, "two classes").unwrap();
    assert_eq!(std::fs::read(&keep).unwrap(), b"old figure", "the figure was written into the old file");
    let dec = png::Decoder::new(std::fs::File::open(&p).unwrap());
    let mut r = dec.read_info().unwrap();
    let (w, h) = (r.info().width, r.info().height);
    assert!(w >= 900 && h >= 500, "{w}×{h}");
    let mut buf = vec![0; r.output_buffer_size()];
    r.next_frame(&mut buf).unwrap();
    // Not blank: many distinct colours (the colour map, anti-aliased lines).
    let mut colours: Vec<[u8; 3]> = buf.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 500, "{} colours", colours.len());
    // Nothing but the figure and the link in the folder (no temporaries left).
    let mut names: Vec<String> =
        std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["flow.png", "keep"]);
    // A figure into a missing folder fails and leaves nothing.
    let bad = d.path().join("missing").join("flow.png");
    assert!(plot_flow_2d(&f, &[-3.0, -2.0], &[3.0, 2.0], &Overlay::default(), &bad, "x").is_err());
    assert!(!d.path().join("missing").exists());
}

/// A 3-D model: three classes on the axes, α SVs only.
fn three_d() -> CoreField<f64, 3> {
    let mut m: Box<Standard<f64, 3>> = Standard::boxed();
    (m.epsilon, m.fade_radius) = (0.05, 0.05);
    let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let neg = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
    for (label, x) in [("a", [1.0, 0.0, 0.0]), ("b", [-1.0, 0.0, 0.0]), ("c", [0.0, 1.2, 0.0])] {
        let base = BaseDs::linear(neg, eye).unwrap();
        let mut c = Class::new(label, x, 1.0, 0.0, [0.0; 3], base).unwrap();
        c.set_centres(&[Centre::new(x, 1.0, 0.0, [1.0, 0.0, 0.0])]).unwrap();
        m.push_class(c).unwrap();
    }
    m.validate().unwrap();
    CoreField(m)
}

#[test]
fn planes_and_3d_svgs_have_one_colour_scale_and_the_region_borders() {
    let f = three_d();
    let d = tempfile::tempdir().unwrap();
    let (lo, hi) = ([-2.0, -2.0, -0.3], [2.0, 2.0, 0.3]);
    let p = d.path().join("planes.svg");
    plot_planes(&f, &[1.0, 0.0, 0.0], &lo, &hi, &Overlay { near: Some(0.2), ..Overlay::default() }, &p, "planes")
        .unwrap();
    let svg = std::fs::read_to_string(&p).unwrap();
    let t = texts(&svg);
    assert_eq!(t.iter().filter(|s| *s == "max_m h_m(x)").count(), 1, "one colour bar: {t:?}");
    assert_eq!(t.iter().filter(|s| s.starts_with("plane x")).count(), 3);
    // Equal aspect: the thin x2 range is widened to the others' (a cube), so every panel's
    // axes span the same length; the x2 axis of plane x1 = 0 reaches ±2.
    assert!(t.iter().any(|s| s == "-2" || s == "-2.0") && t.iter().any(|s| s == "2" || s == "2.0"), "{t:?}");
    let starts: Vec<Vec<f64>> = vec![vec![1.5, 1.5, 0.2], vec![-1.5, 0.5, -0.2]];
    let trajs: Vec<_> =
        starts.iter().map(|s| simulate(&f, s, &SimOptions { record_every: 5, ..SimOptions::default() })).collect();
    let p = d.path().join("t3d.svg");
    plot_3d(&f, None, Some(10.0), &trajs, &lo, &hi, &p, "trajectories").unwrap();
    let t = texts(&std::fs::read_to_string(&p).unwrap());
    assert!(t.iter().any(|s| s.contains("region borders")), "{t:?}");
    assert!(t.iter().any(|s| s.contains("σ = ") && s.contains("C = 10")), "σ and C in the subtitle: {t:?}");
    assert!(t.iter().any(|s| s.contains("simulated, ends in class")), "{t:?}");
    assert!(!t.iter().any(|s| s == "demonstrations"), "no data, no demonstrations entry: {t:?}");
}

fn gridsearch() -> GridSearch {
    let mut folds = vec![];
    let mut summary = vec![];
    for (s, base) in [(0.3, 20.0), (0.6, 10.0), (0.9, 12.0)] {
        for (k, l) in ["A", "B"].iter().enumerate() {
            for fold in 0..3 {
                let e = base + k as f64 + fold as f64;
                folds.push(FoldResult {
                    sigma: s,
                    c: 10.0,
                    fold,
                    class: l.to_string(),
                    train_em: e / 2.0,
                    test_em: e,
                    svs: 5,
                    error: None,
                });
            }
            let e = base + k as f64 + 1.0;
            summary.push(Summary {
                sigma: s,
                c: 10.0,
                class: l.to_string(),
                train_em: e / 2.0,
                test_em: e,
                folds_ok: 3,
            });
        }
    }
    let flow = [(0.3, false), (0.6, true), (0.9, true)]
        .into_iter()
        .map(|(s, passed)| FlowScore {
            sigma: s,
            c: 10.0,
            grid_fraction: vec![if passed { 1.0 } else { 0.7 }; 2],
            r_roa: vec![0.8, 0.9],
            non_finite: 0,
            sv_fraction: 0.05,
            passed,
            error: None,
            certified: Some(passed),
        })
        .collect();
    GridSearch {
        folds,
        summary,
        best_sigma: 0.6,
        best_c: 10.0,
        best_test_em: 11.5,
        labels: vec!["A".into(), "B".into()],
        flow,
        selection: "least mean test e_m among the (σ, C) whose flow passes".into(),
    }
}

#[test]
fn gridsearch_svg_shows_bands_the_flow_criteria_and_the_chosen_sigma() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("gs.svg");
    plot_gridsearch(&gridsearch(), &p, "e_m vs σ").unwrap();
    let svg = std::fs::read_to_string(&p).unwrap();
    let t = texts(&svg);
    for want in [
        "selected σ = 0.6",
        "class A: test e_m, mean ± std over folds",
        "worst class: grid starts converged",
        "worst class: r_ROA",
        "σ passes every flow criterion",
        "σ fails a flow criterion",
        "≥ 0.99",
    ] {
        assert!(t.iter().any(|s| s.contains(want)), "no '{want}' in {t:?}");
    }
    // The ± std bands are filled polygons (one per class and curve).
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let bands =
        doc.descendants().filter(|n| n.has_tag_name("polygon") && n.attribute("fill-opacity").is_some()).count();
    assert!(bands >= 4, "{bands} bands");
}

#[test]
fn robot_events_are_found_and_drawn() {
    use asvm_train::robot::plot::{events, path_png};
    use asvm_train::robot::{run_scenario, RunConfig, Start};
    use firmware_sim::plant::Scenario;
    // One grasp point 0.1 m from the object's origin, approached along a plain linear DS.
    let mut m: Box<Standard<f32, 3>> = Standard::boxed();
    (m.epsilon, m.fade_radius) = (0.05, 0.05);
    let base = BaseDs::linear(
        [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    )
    .unwrap();
    let mut c = Class::new("handle", [0.1, 0.0, 0.0], 1.0, 0.0, [0.0; 3], base).unwrap();
    c.set_centres(&[Centre::new([0.1, 0.0, 0.0], 1.0, 0.0, [1.0, 0.0, 0.0])]).unwrap();
    m.push_class(c).unwrap();
    m.validate().unwrap();
    let run = run_scenario(&m, Scenario::Moved, 1, &Start::Random, &RunConfig::default(), true).unwrap();
    let ev = events(&run);
    let sc = &run.scene;
    let moved = ev.iter().find(|e| e.what.contains("object moved")).unwrap_or_else(|| panic!("{ev:?}"));
    assert!((moved.t - sc.event_time).abs() < 1e-9 && moved.until == Some(sc.event_time + sc.move_duration));
    assert!((run.samples[moved.sample].t - sc.event_time).abs() < 2.0 * sc.dt);
    // Sorted in time; a reach, if any, is the run's.
    assert!(ev.windows(2).all(|w| w[0].t <= w[1].t));
    if let Some(r) = ev.iter().find(|e| e.what.starts_with("reached")) {
        assert!((r.t - run.outcome.time_s).abs() < 1e-9);
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("path.svg");
    path_png(&run, &p).unwrap();
    let t = texts(&std::fs::read_to_string(&p).unwrap());
    for want in ["distance from the flange to each grasp point", "object moved", "reach tolerance 5 mm", "time t (s)"] {
        assert!(t.iter().any(|s| s.contains(want)), "no '{want}' in {t:?}");
    }
}

#[test]
fn report_takes_format_svg_and_refuses_other_formats() {
    let bin = env!("CARGO_BIN_EXE_asvm");
    let d = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let o = std::process::Command::new(bin).current_dir(d.path()).args(args).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "asvm {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    };
    run(&["example", "curved-2d", "--demos", "2", "--samples", "20", "-o", "d.csv"]);
    run(&["fit", "d.csv", "--sigma", "0.8", "-o", "m.asvm"]);
    run(&["report", "m.asvm", "d.csv", "-o", "rep", "--format", "svg"]);
    let svg = std::fs::read_to_string(d.path().join("rep/flow.svg")).unwrap();
    let t = texts(&svg);
    let labels: Vec<String> = {
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.path().join("rep/report.json")).unwrap()).unwrap();
        r["classes"].as_array().unwrap().iter().map(|c| c["label"].as_str().unwrap().to_string()).collect()
    };
    assert_eq!(labels.len(), 4);
    for l in &labels {
        assert!(t.iter().any(|s| s == l), "no region label '{l}' in {t:?}");
    }
    assert!(!Path::new(&d.path().join("rep/flow.png")).exists());
    let o = std::process::Command::new(bin)
        .current_dir(d.path())
        .args(["report", "m.asvm", "d.csv", "-o", "rep2", "--format", "jpeg"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("png, svg"), "{}", String::from_utf8_lossy(&o.stderr));
}
