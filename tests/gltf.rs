//! glTF import: the two corpus characters (a Mixamo soldier, a robot whose feet are IK
//! controller bones), node transforms folded into the skeleton against an independent
//! product of the file's node matrices, and the three sampler interpolations against their
//! formulas on a file written here.

use std::path::{Path, PathBuf};

use footfall::offline::gltf::{is_gltf, read_gltf};
use footfall::offline::import::import_named;
use footfall::offline::units::Unit;
use footfall::offline::{ImportOptions, import_file};
use glam::{Mat4, Quat, Vec3};

mod common;

fn corpus(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/corpus/gltf")
        .join(name)
}

/// `scenario` run on `db` with every character's world joints kept, and its figures.
fn run_with_joints(
    db: &std::sync::Arc<footfall::db::Database>,
    scenario: &footfall::sim::Scenario,
) -> (footfall::sim::Recording, footfall::sim::Summary) {
    let settings = Default::default();
    let output = footfall::sim::Output {
        keep: true,
        joints: true,
        ..Default::default()
    };
    let (rec, _) = footfall::sim::run(
        db,
        scenario,
        &settings,
        1,
        &output,
        footfall::search::Budget::Unlimited,
    )
    .unwrap();
    let summary = footfall::sim::measure(&rec, scenario, &settings).unwrap();
    (rec, summary)
}

#[test]
fn the_soldier_imports_with_its_legs_units_and_four_animations() {
    let path = corpus("Soldier.glb");
    assert!(is_gltf(&path));
    let clips = import_file(&path, &ImportOptions::default()).unwrap();
    let names: Vec<&str> = clips.iter().map(|c| c.clip.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "Soldier#Idle",
            "Soldier#Run",
            "Soldier#TPose",
            "Soldier#Walk"
        ]
    );
    for c in &clips {
        assert_eq!(c.clip.skeleton.joint_count(), 49);
        assert_eq!(c.clip.skeleton.joints[0].name, "mixamorig:Hips");
        // The "Character" node scales the rig to 0.18 m: the standing height picks x 10.
        assert_eq!(
            c.unit_source,
            footfall::offline::import::UnitSource::Guessed {
                unit: Unit::GltfScaled(1)
            }
        );
        assert!(
            (1.6..1.9).contains(&c.standing_height),
            "{}",
            c.standing_height
        );
        let legs: Vec<(&str, &str)> = c
            .rig
            .legs
            .iter()
            .map(|l| {
                (
                    c.clip.skeleton.joints[l.hip].name.as_str(),
                    c.clip.skeleton.joints[l.ankle].name.as_str(),
                )
            })
            .collect();
        assert_eq!(
            legs,
            [
                ("mixamorig:LeftUpLeg", "mixamorig:LeftFoot"),
                ("mixamorig:RightUpLeg", "mixamorig:RightFoot")
            ]
        );
        let [l, r] = [0, 1].map(|i| c.rig.legs[i].foot_length);
        println!("{}: feet {l:.3} and {r:.3} m", c.clip.name);
        if c.clip.name == "Soldier#Idle" {
            // Standing, the feet calibrate alike (walking on the spot, see the in-place test).
            assert!(
                (0.1..0.3).contains(&l) && (l - r).abs() < 0.25 * l.max(r),
                "{}: feet {l} and {r} m",
                c.clip.name
            );
        }
        // Y up: the head above the hips above the feet.
        let head = c
            .clip
            .skeleton
            .joints
            .iter()
            .position(|j| j.name.ends_with("Head"))
            .unwrap();
        let f = c.clip.frames() / 2;
        let y = |j: usize| c.model.translation(j, f).y;
        assert!(
            y(head) > y(0) && y(0) > y(c.rig.legs[0].ankle),
            "not upright"
        );
    }
    // Keyframe rate 24 fps; Walk 1.0 s, Run 0.667 s (the last key included).
    let walk = &clips[3];
    assert_eq!(walk.clip.fps(), 24.0);
    assert_eq!(walk.clip.frames(), 25);
    assert_eq!(clips[1].clip.frames(), 17);
    // It walks on the spot, and gets the root motion of its feet (see the in-place test).
    assert!(walk.in_place.is_some());
    // One animation by name, as the command line takes it; a wrong name lists them.
    let spec = PathBuf::from(format!("{}#Run", path.display()));
    let run = import_named(&spec, &ImportOptions::default()).unwrap();
    assert_eq!(run.len(), 1);
    assert_eq!(run[0].clip.name, "Soldier#Run");
    let e = import_named(
        &PathBuf::from(format!("{}#Jog", path.display())),
        &ImportOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("no animation \"Jog\"") && e.contains("Walk"),
        "{e}"
    );
}

#[test]
fn the_robots_controller_feet_are_found_and_driven() {
    let path = corpus("RobotExpressive.glb");
    let file = read_gltf(&path, None).unwrap();
    assert_eq!(file.skeleton.joint_count(), 43);
    assert_eq!(file.clips.len(), 14);
    for c in &file.clips {
        assert_eq!(c.fps(), 24.0, "{}", c.name);
    }
    let walking = file
        .clips
        .iter()
        .find(|c| c.name == "RobotExpressive#Walking")
        .unwrap();
    assert_eq!(walking.frames(), 24);
    // Its feet are IK-controller bones under the root, beside the legs: each leg's chain is
    // its own hip and knee, with the controller as the ankle.
    let clips = import_file(&path, &ImportOptions::default()).unwrap();
    let walk = clips
        .iter()
        .find(|c| c.clip.name == "RobotExpressive#Walking")
        .unwrap();
    let names = |j: usize| walk.clip.skeleton.joints[j].name.as_str();
    let chains: Vec<[&str; 3]> = walk
        .rig
        .legs
        .iter()
        .map(|l| [names(l.hip), names(l.knee), names(l.ankle)])
        .collect();
    assert_eq!(
        chains,
        [
            ["UpperLeg.L", "LowerLeg.L", "Foot.L"],
            ["UpperLeg.R", "LowerLeg.R", "Foot.R"]
        ]
    );
    // It walks on the spot too, and gets its feet's root motion.
    let w = walk.in_place.expect("in place");
    println!(
        "robot walk: {:.2} m/s ({:.2} m standing)",
        w.speed, walk.standing_height
    );
    assert!(w.speed > 0.5 * walk.standing_height && w.speed < 2.0 * walk.standing_height);
    // It bakes and walks: the runtime's leg IK turns the hip and knee and places the
    // controller (under the root) where the knee's turn carries the ankle, and every joint
    // under the controller with it.
    let config = footfall::offline::bake::BakeConfig {
        mirror: true,
        ..Default::default()
    };
    let (bytes, _) =
        footfall::offline::bake::bake_to_bytes(std::slice::from_ref(&path), &config, &|| {})
            .unwrap();
    let db = std::sync::Arc::new(footfall::db::Database::from_bytes(&bytes).unwrap());
    footfall::runtime::locomotion::LocomotionData::new(db.clone())
        .expect("the runtime takes the controller feet");
    let skel = &db.schema().skeletons[0];
    let foot = skel.joints.iter().position(|j| j.name == "Foot.L").unwrap();
    let knee = skel
        .joints
        .iter()
        .position(|j| j.name == "LowerLeg.L")
        .unwrap();
    assert_eq!(
        skel.joints[foot].parent,
        Some(0),
        "the controller hangs from the root"
    );
    let scenarios = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/scenarios");
    let scenario = footfall::sim::Scenario::read(&scenarios.join("s_curve.json")).unwrap();
    let (rec, m) = run_with_joints(&db, &scenario);
    let p = &m.posed;
    println!(
        "robot s_curve: contact p99 {:.1} mm, slide {:.2}/{:.2} mm/frame, penetration {:.2} %, bones {:.2} mm",
        p.contact_p99_m * 1e3,
        p.slide_mean_mm,
        p.slide_p99_mm,
        p.penetration * 100.0,
        p.bone_error_max_m * 1e3
    );
    assert!(p.contact_p99_m < 0.01 && p.slide_mean_mm < 0.3 && p.slide_p99_mm < 2.0);
    assert!(p.penetration < 0.005 && p.bone_error_max_m < 1e-3);
    // The IK turns the leg and does not stretch it, and a transition's blend (the
    // controller's offset in character space, the knee's in local rotations) keeps the
    // knee as far from the controller as the clip does: within 5 cm of the two clip frames
    // played, everywhere (between two 24 fps keys the controller moves along a straight
    // line while the knee turns, up to 4 cm closer; a blend without the correction pulled
    // them 11 cm apart).
    let mut clip_length = vec![0.0f32; db.frames()];
    // The frame after each one as the clip plays it (a looping clip's first after its last).
    let mut next_frame = vec![0usize; db.frames()];
    for (c, clip) in db.clips().iter().enumerate() {
        let (first, frames) = (clip.first_frame.get() as usize, clip.frames.get() as usize);
        let looping = clip.flags.get() & footfall::db::format::clip_flags::LOOPING != 0;
        for f in 0..frames {
            next_frame[first + f] = match f + 1 {
                k if k < frames => first + k,
                _ if looping => first,
                _ => first + f,
            };
        }
        let sk = &db.schema().skeletons[clip.skeleton.get() as usize];
        let n = sk.joints.len();
        let (mut rot, mut pos) = (vec![Quat::IDENTITY; n], vec![Vec3::ZERO; n]);
        for f in 0..clip.frames.get() as usize {
            db.pose(c, f, &mut rot, &mut pos).unwrap();
            let (mut wr, mut wp) = (rot.clone(), pos.clone());
            for j in 0..n {
                if let Some(p) = sk.joints[j].parent {
                    wp[j] = wp[p] + wr[p] * pos[j];
                    wr[j] = wr[p] * rot[j];
                }
            }
            clip_length[clip.first_frame.get() as usize + f] = wp[knee].distance(wp[foot]);
        }
    }
    let mut worst = 0.0f32;
    for (f, (_, j)) in rec.joints.iter().enumerate() {
        let g = rec.played[f] as usize;
        let (a, b) = (clip_length[g], clip_length[next_frame[g]]);
        let d = j[knee].distance(j[foot]);
        worst = worst.max((a.min(b) - d).max(d - a.max(b)));
    }
    println!(
        "robot: knee to controller within {:.1} mm of the clip frames played",
        worst * 1e3
    );
    assert!(worst < 0.05, "{worst}");
}

/// World matrices of every node, from the file's own transforms (an independent product).
fn node_worlds(doc: &gltf::Document, local: &[Mat4]) -> Vec<Mat4> {
    let mut parent = vec![None; local.len()];
    for n in doc.nodes() {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    (0..local.len())
        .map(|mut i| {
            let mut m = local[i];
            while let Some(p) = parent[i] {
                m = local[p] * m;
                i = p;
            }
            m
        })
        .collect()
}

#[test]
fn folded_joints_are_where_the_files_node_matrices_put_them() {
    for name in ["Soldier.glb", "RobotExpressive.glb"] {
        let path = corpus(name);
        let file = read_gltf(&path, None).unwrap();
        // The document and its binary chunk (both files are .glb with one buffer).
        let g = gltf::Gltf::open(&path).unwrap();
        let blob = g.blob.clone().unwrap();
        let doc = g.document;
        // The TPose (or first) animation's first keys, applied to the nodes they move.
        let mut local: Vec<Mat4> = doc
            .nodes()
            .map(|n| Mat4::from_cols_array_2d(&n.transform().matrix()))
            .collect();
        let anim = doc.animations().next().unwrap();
        let mut trs: Vec<(Vec3, Quat, Vec3)> = doc
            .nodes()
            .map(|n| {
                let (t, r, s) = n.transform().decomposed();
                (Vec3::from(t), Quat::from_array(r), Vec3::from(s))
            })
            .collect();
        for c in anim.channels() {
            let reader = c.reader(|_| Some(&blob[..]));
            let k = c.target().node().index();
            match reader.read_outputs().unwrap() {
                gltf::animation::util::ReadOutputs::Translations(mut v) => {
                    trs[k].0 = Vec3::from(v.next().unwrap())
                }
                gltf::animation::util::ReadOutputs::Rotations(r) => {
                    trs[k].1 = Quat::from_array(r.into_f32().next().unwrap())
                }
                _ => {}
            }
        }
        for (m, (t, r, s)) in local.iter_mut().zip(&trs) {
            *m = Mat4::from_scale_rotation_translation(*s, *r, *t);
        }
        let world = node_worlds(&doc, &local);
        let clip = &file.clips[0];
        let model = clip.model_poses();
        let scale = world[file.nodes[0]].to_scale_rotation_translation().0.x
            / doc
                .nodes()
                .nth(file.nodes[0])
                .unwrap()
                .transform()
                .decomposed()
                .2[0];
        let mut worst = 0.0f32;
        for (k, &n) in file.nodes.iter().enumerate() {
            let want = world[n].w_axis.truncate();
            let got = model.translation(k, 0);
            worst = worst.max((want - got).length() / scale.max(1e-9));
        }
        // Compared in the skeleton's own units (before the scene's scale).
        assert!(worst < 1e-3, "{name}: joints {worst} off");
    }
}

/// Writes a two-joint glTF with one animation per interpolation, keys at 0 and 1 s.
fn sampler_file(dir: &Path) -> PathBuf {
    use base64::Engine as _;
    let mut bin: Vec<u8> = Vec::new();
    let mut push = |v: &[f32]| {
        let at = bin.len();
        for x in v {
            bin.extend_from_slice(&x.to_le_bytes());
        }
        at
    };
    let times = push(&[0.0, 1.0]);
    let linear = push(&[0.0, 1.0, 0.0, 2.0, 3.0, 0.0]);
    let step = push(&[0.0, 1.0, 0.0, 2.0, 3.0, 0.0]);
    // CUBICSPLINE: in-tangent, value, out-tangent per key; zero tangents (a smoothstep).
    let cubic = push(
        &[0.0; 3]
            .iter()
            .chain(&[0.0, 1.0, 0.0])
            .chain(&[0.0; 3])
            .chain(&[0.0; 3])
            .chain(&[2.0, 3.0, 0.0])
            .chain(&[0.0; 3])
            .copied()
            .collect::<Vec<f32>>(),
    );
    let half = std::f32::consts::FRAC_1_SQRT_2;
    let rot = push(&[0.0, 0.0, 0.0, 1.0, 0.0, half, 0.0, half]);
    let ibm = push(
        &Mat4::IDENTITY
            .to_cols_array()
            .iter()
            .chain(&Mat4::IDENTITY.to_cols_array())
            .copied()
            .collect::<Vec<f32>>(),
    );
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let view = |offset: usize, len: usize| {
        format!(r#"{{"buffer":0,"byteOffset":{offset},"byteLength":{len}}}"#)
    };
    let json = format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "scene": 0,
  "scenes": [{{"nodes": [0]}}],
  "nodes": [
    {{"name": "Root", "children": [1], "scale": [2, 2, 2]}},
    {{"name": "Hips", "children": [2], "translation": [0, 1, 0]}},
    {{"name": "Spine", "translation": [0, 0.5, 0]}},
    {{"name": "Mesh", "skin": 0}}
  ],
  "skins": [{{"joints": [1, 2], "inverseBindMatrices": 6}}],
  "buffers": [{{"byteLength": {len}, "uri": "{uri}"}}],
  "bufferViews": [{v0}, {v1}, {v2}, {v3}, {v4}, {v5}],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [1]}},
    {{"bufferView": 1, "componentType": 5126, "count": 2, "type": "VEC3"}},
    {{"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC3"}},
    {{"bufferView": 3, "componentType": 5126, "count": 6, "type": "VEC3"}},
    {{"bufferView": 4, "componentType": 5126, "count": 2, "type": "VEC4"}},
    {{"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [1]}},
    {{"bufferView": 5, "componentType": 5126, "count": 2, "type": "MAT4"}}
  ],
  "animations": [
    {{"name": "linear", "samplers": [{{"input": 0, "output": 1, "interpolation": "LINEAR"}}, {{"input": 5, "output": 4, "interpolation": "LINEAR"}}],
      "channels": [{{"sampler": 0, "target": {{"node": 1, "path": "translation"}}}}, {{"sampler": 1, "target": {{"node": 2, "path": "rotation"}}}}]}},
    {{"name": "step", "samplers": [{{"input": 0, "output": 2, "interpolation": "STEP"}}],
      "channels": [{{"sampler": 0, "target": {{"node": 1, "path": "translation"}}}}]}},
    {{"name": "cubic", "samplers": [{{"input": 0, "output": 3, "interpolation": "CUBICSPLINE"}}],
      "channels": [{{"sampler": 0, "target": {{"node": 1, "path": "translation"}}}}]}}
  ]
}}"#,
        len = bin.len(),
        v0 = view(times, 8),
        v1 = view(linear, 24),
        v2 = view(step, 24),
        v3 = view(cubic, 72),
        v4 = view(rot, 32),
        v5 = view(ibm, 128),
    );
    let path = dir.join("samplers.gltf");
    std::fs::write(&path, json).unwrap();
    path
}

#[test]
fn samplers_interpolate_as_the_specification_says() {
    let dir = std::env::temp_dir().join(format!("footfall-gltf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = sampler_file(&dir);
    let file = read_gltf(&path, Some(4.0)).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(file.skeleton.joint_count(), 2);
    let [linear, step, cubic] = &file.clips[..] else {
        panic!("{} clips", file.clips.len())
    };
    assert_eq!(linear.name, "samplers#linear");
    assert_eq!(linear.frames(), 5);
    // The root node's scale 2 is folded into every length.
    assert_eq!(file.skeleton.joints[1].offset, Vec3::new(0.0, 1.0, 0.0));
    let half = std::f32::consts::FRAC_1_SQRT_2;
    for f in 0..5 {
        let u = f as f32 / 4.0;
        let a = Vec3::new(0.0, 1.0, 0.0);
        let b = Vec3::new(2.0, 3.0, 0.0);
        let lin = (a + (b - a) * u) * 2.0;
        assert!(
            (linear.local.translation(0, f) - lin).length() < 1e-5,
            "linear {f}"
        );
        let st = if f < 4 { a * 2.0 } else { b * 2.0 };
        assert!(
            (step.local.translation(0, f) - st).length() < 1e-5,
            "step {f}"
        );
        let s = u * u * (3.0 - 2.0 * u);
        let cu = (a + (b - a) * s) * 2.0;
        assert!(
            (cubic.local.translation(0, f) - cu).length() < 1e-5,
            "cubic {f}"
        );
        // Rotations slerp: 0 to 90 degrees about Y.
        let want = Quat::IDENTITY.slerp(Quat::from_xyzw(0.0, half, 0.0, half), u);
        assert!(
            linear.local.rotation(1, f).angle_between(want) < 1e-4,
            "slerp {f}"
        );
        // A joint an animation does not move keeps its rest transform.
        assert!((step.local.translation(1, f) - Vec3::new(0.0, 1.0, 0.0)).length() < 1e-6);
    }
}

/// Planted slide of a clip: mean and largest horizontal footbase motion between
/// consecutive frames of each plant, metres per frame, over every leg.
fn planted_slide(c: &footfall::offline::ImportedClip) -> (f32, f32, usize) {
    use footfall::offline::strides::{AnalysisOptions, analyse};
    let a = analyse(c, &AnalysisOptions::default());
    let (mut sum, mut max, mut n) = (0.0f32, 0.0f32, 0usize);
    for (leg, plants) in a.plants.iter().enumerate() {
        let fb = &a.footbase[leg].position;
        for p in plants {
            for f in p.start + 1..=p.end.min(fb.len() - 1) {
                let d = fb[f] - fb[f - 1];
                let d = Vec3::new(d.x, 0.0, d.z).length();
                sum += d;
                max = max.max(d);
                n += 1;
            }
        }
    }
    (
        sum / n.max(1) as f32,
        max,
        a.plants.iter().map(Vec::len).sum(),
    )
}

#[test]
fn walking_on_the_spot_gets_the_root_motion_of_its_planted_feet() {
    let path = corpus("Soldier.glb");
    let clips = import_file(&path, &ImportOptions::default()).unwrap();
    let by = |n: &str| clips.iter().find(|c| c.clip.name == n).unwrap();
    let (walk, run, idle) = (by("Soldier#Walk"), by("Soldier#Run"), by("Soldier#Idle"));
    // Standing is not walking on the spot; walking and running are.
    assert!(idle.in_place.is_none());
    let w = walk.in_place.expect("the walk is detected as in place");
    let r = run.in_place.expect("the run is detected as in place");
    let (slide, slide_max, plants) = planted_slide(walk);
    println!(
        "walk: {:.2} m/s over {:.2} m, {plants} plants, planted slide {:.2} mm/frame (max {:.2}); run: {:.2} m/s over {:.2} m, {} plants",
        w.speed,
        w.distance,
        slide * 1e3,
        slide_max * 1e3,
        r.speed,
        r.distance,
        planted_slide(run).2
    );
    assert!((1.0..2.2).contains(&w.speed), "walk at {} m/s", w.speed);
    assert!((2.2..5.0).contains(&r.speed), "run at {} m/s", r.speed);
    // The reconstructed walk has a plant per foot and strides a person's length.
    use footfall::offline::strides::{AnalysisOptions, analyse};
    let a = analyse(walk, &AnalysisOptions::default());
    assert!(a.plants.iter().all(|p| !p.is_empty()), "{:?}", a.plants);
    let lengths: Vec<f32> = a.strides.length.clone();
    assert!(
        lengths.iter().any(|&l| (1.2..2.2).contains(&l)),
        "strides {lengths:?}"
    );
    // The motion keeps planted feet still.
    assert!(slide < 1e-3, "planted slide {} mm/frame", slide * 1e3);
    // Without the reconstruction, the clip stays on the spot and nothing plants.
    let raw = import_named(
        &PathBuf::from(format!("{}#Walk", path.display())),
        &ImportOptions {
            reconstruct_in_place: false,
            ..ImportOptions::default()
        },
    )
    .unwrap();
    assert!(raw[0].in_place.is_none() && raw[0].root_motion.path_length() < 0.3);
}

/// Both corpus characters' walks and runs on the spot, reconstructed: speed, stride length
/// and planted slide, each printed and asserted: the aim, at most 1 mm per frame, of the
/// footbase (what the reconstruction keeps still, by the plants the stride analysis finds)
/// and, independently, of the sole point on the ground. Not met for the robot's run: each
/// foot touches down for one or two keys of 24 between 2.5 m flights, rising 20 cm a key
/// on either side; reconstructed again from the ankles' lowest frames (the first guess
/// found no plant) it runs at 6.3 m/s, but the stride analysis finds the left foot's plant
/// only (the right one's vertical speed is never below its contact thresholds), so only
/// its speed is checked.
#[test]
fn both_characters_walks_and_runs_get_root_motion_that_keeps_planted_feet_still() {
    use footfall::offline::strides::{AnalysisOptions, analyse};
    for (file, walk, run) in [
        ("Soldier.glb", "Soldier#Walk", "Soldier#Run"),
        (
            "RobotExpressive.glb",
            "RobotExpressive#Walking",
            "RobotExpressive#Running",
        ),
    ] {
        let clips = import_file(&corpus(file), &ImportOptions::default()).unwrap();
        for (name, speeds) in [(walk, 0.5..1.3), (run, 1.0..2.5)] {
            let c = clips.iter().find(|c| c.clip.name == name).unwrap();
            let ip = c.in_place.expect("in place");
            let (slide, slide_max, plants) = planted_slide(c);
            let a = analyse(c, &AnalysisOptions::default());
            // Independently of the footbase (which the reconstruction keeps still): the sole
            // point on the ground (the lower of heel and toe) of each planted foot.
            let (mut sole_sum, mut sole_n) = (0.0f32, 0usize);
            for (leg, plants) in a.plants.iter().enumerate() {
                let l = &c.rig.legs[leg];
                for p in plants {
                    for f in p.start + 1..=p.end {
                        let at = |f: usize| {
                            let (h, t) = (
                                l.heel.position(&c.model, f),
                                l.toe_tip.position(&c.model, f),
                            );
                            if h.y <= t.y { (h, t) } else { (t, h) }
                        };
                        let ((a0, b0), (a1, b1)) = (at(f - 1), at(f));
                        // The point that is down at both frames; else the one that moved least.
                        let d = |p: Vec3, q: Vec3| Vec3::new(q.x - p.x, 0.0, q.z - p.z).length();
                        sole_sum += d(a0, a1).min(d(b0, b1));
                        sole_n += 1;
                    }
                }
            }
            let sole = sole_sum / sole_n.max(1) as f32;
            let mean_stride = a.strides.length.iter().sum::<f32>() / a.strides.length.len() as f32;
            let height = c.standing_height;
            println!(
                "{name}: {:.2} m/s ({:.2} heights/s), strides {:.2} m, {plants} plants, planted slide {:.2} mm/frame (max {:.2}) of the footbase, {:.2} of the sole point down",
                ip.speed,
                ip.speed / height,
                mean_stride,
                slide * 1e3,
                slide_max * 1e3,
                sole * 1e3
            );
            assert!(
                speeds.contains(&(ip.speed / height)),
                "{name}: {} m/s",
                ip.speed
            );
            assert!(
                a.plants.iter().all(|p| !p.is_empty()),
                "{name}: {:?}",
                a.plants
            );
            // A stride (two steps) is up to about two body heights at a run; each full one
            // is as long as the reconstructed root travels in its time.
            assert!(
                (0.3..2.1).contains(&(mean_stride / height)),
                "{name}: strides {:?}",
                a.strides.length
            );
            use footfall::anim::stride::flags::{PARTIAL_END, PARTIAL_START};
            for s in 0..a.strides.len() {
                if a.strides.flags[s] & (PARTIAL_START | PARTIAL_END) == 0 {
                    let travelled = ip.speed * a.strides.duration[s];
                    println!(
                        "  full stride {s}: {:.2} m in {:.2} s, root {:.2} m",
                        a.strides.length[s], a.strides.duration[s], travelled
                    );
                    assert!(
                        (a.strides.length[s] - travelled).abs() < 0.15 * travelled,
                        "{name}: stride {s} of {} m in {} s at {} m/s",
                        a.strides.length[s],
                        a.strides.duration[s],
                        ip.speed
                    );
                }
            }
            assert!(
                slide <= 1e-3,
                "{name}: planted slide {} mm/frame",
                slide * 1e3
            );
            assert!(
                sole <= 1e-3,
                "{name}: the sole point slides {} mm/frame",
                sole * 1e3
            );
        }
    }
}

/// The Khronos validator's verdict on `files` (errors, warnings, warning codes), when
/// `FOOTFALL_GLTF_VALIDATOR` names the folder `gltf-validator` is installed in (`.ci/run`
/// installs it); `None` otherwise.
fn khronos_validator(files: &[PathBuf]) -> Option<Vec<(u64, u64, String)>> {
    std::env::var_os("FOOTFALL_GLTF_VALIDATOR")?;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/gltf_validate.js");
    let out = std::process::Command::new("node")
        .arg(script)
        .args(files)
        .output()
        .expect("node runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                (
                    v["errors"].as_u64().unwrap(),
                    v["warnings"].as_u64().unwrap(),
                    v["codes"].to_string(),
                )
            })
            .collect(),
    )
}

/// The largest distance between the run's world joints (after IK) and a clip read back
/// from an exported file, over every frame and joint.
fn worst_against_run(rec: &footfall::sim::Recording, c: usize, clip: &footfall::anim::Clip) -> f32 {
    let n = rec.names.len();
    let model = clip.model_poses();
    assert_eq!(model.frames(), rec.frames, "{}: frames", clip.name);
    let mut worst = 0.0f32;
    for (f, (_, joints)) in rec.joints.iter().skip(c).step_by(n).enumerate() {
        for (j, p) in joints.iter().enumerate() {
            worst = worst.max((model.translation(j, f) - *p).length());
        }
    }
    worst
}

/// A database baked (mirrored: a character moves between a skeleton and its mirror
/// image's) from `inputs`, and the first `seconds` of the `s_curve` scenario run on it with
/// every pose kept for export.
fn exported_run(
    inputs: &[PathBuf],
    seconds: f32,
) -> (
    std::sync::Arc<footfall::db::Database>,
    footfall::sim::Recording,
    Box<dyn footfall::runtime::ground::Ground>,
) {
    use footfall::offline::bake::{BakeConfig, bake_to_bytes};
    use footfall::sim::{self, Scenario};
    let config = BakeConfig {
        mirror: true,
        ..Default::default()
    };
    let (bytes, _) = bake_to_bytes(inputs, &config, &|| {}).unwrap();
    let db = std::sync::Arc::new(footfall::db::Database::from_bytes(&bytes).unwrap());
    let mut scenario = Scenario::read(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/scenarios/s_curve.json"),
    )
    .unwrap();
    scenario.duration = seconds;
    let output = sim::Output {
        keep: true,
        export: true,
        ..sim::Output::default()
    };
    let (rec, ground) = sim::run(
        &db,
        &scenario,
        &Default::default(),
        1,
        &output,
        footfall::search::Budget::Unlimited,
    )
    .unwrap();
    (db, rec, ground)
}

#[test]
fn exported_animations_read_back_to_the_runs_joints() {
    use footfall::sim;
    let synth = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/synth");
    let inputs: Vec<PathBuf> = ["walk", "run", "turn_right_90", "start_stop", "walk_slow"]
        .iter()
        .map(|n| synth.join(format!("{n}.bvh")))
        .collect();
    let (db, rec, _) = exported_run(&inputs, 4.0);
    let dir = std::env::temp_dir().join(format!("footfall-export-{}", std::process::id()));
    let files = sim::export::write_animations(&dir, &rec, &db.schema().skeletons, None).unwrap();
    assert_eq!(files.len(), 2 * rec.names.len());
    let skeletons: std::collections::BTreeSet<usize> = rec.poses.iter().map(|p| p.0).collect();
    println!("skeletons used: {skeletons:?}");
    for (c, name) in rec.names.iter().enumerate() {
        // BVH, through footfall's parser (metres: no unit guess).
        let bvh = footfall::offline::bvh::parse_bvh_file(&dir.join(format!("{name}.bvh"))).unwrap();
        let worst_bvh = worst_against_run(&rec, c, &bvh);
        // glTF, through the gltf crate's reader (structure) and footfall's importer.
        let glb_path = dir.join(format!("{name}.glb"));
        let g = gltf::Gltf::open(&glb_path).unwrap();
        assert_eq!(
            g.document.skins().next().unwrap().joints().count(),
            bvh.skeleton.joint_count()
        );
        assert_eq!(g.document.animations().count(), 1);
        let file = read_gltf(&glb_path, None).unwrap();
        let worst_glb = worst_against_run(&rec, c, &file.clips[0]);
        println!(
            "{name}: BVH {:.4} mm, glTF {:.4} mm from the run's joints",
            worst_bvh * 1e3,
            worst_glb * 1e3
        );
        assert!(
            worst_bvh < 1e-4 && worst_glb < 1e-4,
            "{name}: {worst_bvh} / {worst_glb} m"
        );
        // The Khronos validator, where installed: not an error nor a warning.
        if let Some(v) = khronos_validator(std::slice::from_ref(&glb_path)) {
            println!("glTF-Validator: {v:?}");
            assert_eq!((v[0].0, v[0].1), (0, 0), "{name}: {}", v[0].2);
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_glb_character_exports_skinned_and_reads_back_to_the_runs_joints() {
    use footfall::sim;
    let source = corpus("Soldier.glb");
    let (db, rec, _) = exported_run(std::slice::from_ref(&source), 3.0);
    let character = sim::export::SkinnedSource::read(&source).unwrap();
    let unit = character.scale_to_metres();
    assert_eq!(unit, 10.0);
    let dir = std::env::temp_dir().join(format!("footfall-skinned-{}", std::process::id()));
    sim::export::write_animations(&dir, &rec, &db.schema().skeletons, Some(&character)).unwrap();
    let glb = dir.join(format!("{}.glb", rec.names[0]));
    // The source's meshes, materials and skin, with the run's animation only.
    let g = gltf::Gltf::open(&glb).unwrap();
    let original = gltf::Gltf::open(&source).unwrap();
    assert_eq!(
        g.document.meshes().count(),
        original.document.meshes().count()
    );
    assert_eq!(
        g.document.materials().count(),
        original.document.materials().count()
    );
    assert_eq!(g.document.skins().count(), 1);
    let anims: Vec<_> = g
        .document
        .animations()
        .map(|a| a.name().unwrap_or("").to_string())
        .collect();
    assert_eq!(anims, [rec.names[0].clone()]);
    // Read back (in the file's own units, its node transforms folded again) and scaled by
    // the unit the source was read with: the run's world joints.
    let mut clip = read_gltf(&glb, None).unwrap().clips.remove(0);
    clip.scale(unit);
    let worst = worst_against_run(&rec, 0, &clip);
    println!("skinned glTF: {:.4} mm from the run's joints", worst * 1e3);
    assert!(worst < 1e-4, "{worst} m");
    // The Khronos validator, where installed: no error, and no warning the source file
    // does not have itself.
    if let Some(v) = khronos_validator(&[glb.clone(), source.clone()]) {
        println!("glTF-Validator: {v:?}");
        assert_eq!(v[0].0, 0, "{}", v[0].2);
        assert_eq!(
            (v[0].1, &v[0].2),
            (v[1].1, &v[1].2),
            "warnings beyond the source's"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The viewer of a run on a glTF database draws the character skinned: in headless
/// Chromium the mesh loads (three.js inlined, nothing fetched, no error), and at two frames
/// metres apart its pixels cover 90 % of the focused character's joints and none of four
/// points a metre to its sides: the mesh stands where the run's skeleton is, posed as it
/// is. A viewer without a mesh carries no three.js. Screenshots under
/// `target/tmp/viewer-skinned/`.
#[test]
fn the_viewer_draws_a_gltf_character_skinned() {
    use footfall::sim::viewer::{Mesh, Run, THREE_BUNDLE, write_viewer};
    let Some(browser) = common::browser() else {
        return;
    };
    let source = corpus("Soldier.glb");
    let (db, rec, ground) = exported_run(std::slice::from_ref(&source), 6.0);
    let character = footfall::sim::export::SkinnedSource::read(&source).unwrap();
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("viewer-skinned");
    std::fs::create_dir_all(&out).unwrap();
    let runs = [Run {
        title: "retargeted",
        recording: &rec,
        summary: None,
    }];
    let mesh = Mesh {
        source: &character,
        skeletons: &db.schema().skeletons,
    };
    let html = out.join("skinned.html");
    write_viewer(&html, "skinned", &runs, ground.as_ref(), Some(&mesh), 1).unwrap();
    let plain = out.join("plain.html");
    write_viewer(&plain, "plain", &runs, ground.as_ref(), None, 1).unwrap();
    let plain_text = std::fs::read_to_string(&plain).unwrap();
    assert!(!plain_text.contains(THREE_BUNDLE.get(..200).unwrap()));
    assert!(plain_text.len() < THREE_BUNDLE.len());
    // The character walks: two frames a few metres apart.
    let root = |f: usize| {
        let r = rec.root[f * rec.names.len()];
        Vec3::new(r[0], r[1], r[2])
    };
    let (a, b) = (60, 300);
    assert!(root(a).distance(root(b)) > 2.0, "{} {}", root(a), root(b));
    let profile = out.join("profile");
    for frame in [a, b] {
        let url = format!("file://{}#frame={frame}&char=0", html.display());
        let dom = common::chromium(browser, &profile, &url, "--dump-dom");
        let data = |k: &str| common::body_data(&dom, k);
        assert_eq!(data("errors"), "0", "frame {frame}");
        assert_eq!(data("mesh"), "ready", "frame {frame}");
        assert_eq!(data("frame"), frame.to_string());
        let count = |v: String| -> (usize, usize) {
            let (k, n) = v.split_once('/').unwrap();
            (k.parse().unwrap(), n.parse().unwrap())
        };
        let (covered, joints) = count(data("mesh-cover"));
        let (beside, points) = count(data("mesh-beside"));
        println!(
            "frame {frame}: the mesh covers {covered}/{joints} joints, {beside}/{points} points beside"
        );
        assert!(
            joints > 40 && covered * 10 >= joints * 9,
            "frame {frame}: {covered}/{joints}"
        );
        assert_eq!((beside, points), (0, 4), "frame {frame}");
        common::chromium(
            browser,
            &profile,
            &url,
            &format!(
                "--screenshot={}",
                out.join(format!("frame-{frame}.png")).display()
            ),
        );
    }
}

/// A database baked from the soldier's clips (in place, 24 fps loops: root motion made from
/// the planted feet, played at 60 Hz through every loop's seam) walks the shipped paths
/// with its feet on the ground, measured on the posed skeleton as the corpus runs are
/// (`tests/locomotion.rs`): planted soles on the ground and still, nothing in the floor,
/// bones rigid; and the root moves on evenly through each seam (at 60 Hz a 24 fps clip
/// had held its last frame for 2.5 frames and then jumped, and a planted foot whose stance
/// spans the seam jumped to its next footstep).
#[test]
fn a_glb_characters_clips_walk_the_paths_with_feet_on_the_ground() {
    use footfall::offline::bake::{BakeConfig, bake_to_bytes};
    use footfall::sim::Scenario;
    let config = BakeConfig {
        mirror: true,
        ..Default::default()
    };
    let (bytes, _) = bake_to_bytes(&[corpus("Soldier.glb")], &config, &|| {}).unwrap();
    let db = std::sync::Arc::new(footfall::db::Database::from_bytes(&bytes).unwrap());
    // The soldier and its mirror image are one family: they animate the same translations
    // (the mirror's right thumb tip alone had, and jumped 0.67 m at every transition).
    let skeletons = &db.schema().skeletons;
    assert_eq!(skeletons.len(), 2);
    assert!(skeletons[0].same_joints(&skeletons[1]));
    let translated =
        |s: usize| -> Vec<bool> { skeletons[s].joints.iter().map(|j| j.translated).collect() };
    assert_eq!(translated(0), translated(1));
    let scenarios = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/scenarios");
    for name in ["straight", "s_curve", "zigzag"] {
        let scenario = Scenario::read(&scenarios.join(format!("{name}.json"))).unwrap();
        let (rec, m) = run_with_joints(&db, &scenario);
        let p = &m.posed;
        // No joint jumps: the largest second difference of any joint (the clips' own 24 fps
        // keys, played at 60 Hz, reach 8 cm at the toes).
        let worst_jump = rec
            .joints
            .windows(3)
            .flat_map(|w| {
                (0..w[1].1.len()).map(move |j| (w[2].1[j] - 2.0 * w[1].1[j] + w[0].1[j]).length())
            })
            .fold(0.0f32, f32::max);
        println!(
            "  the largest joint second difference {:.1} mm",
            worst_jump * 1e3
        );
        assert!(worst_jump < 0.1, "{name}: a joint jumps {worst_jump} m");
        println!(
            "soldier {name}: contact p99 {:.1} mm, slide {:.2}/{:.2} mm/frame, penetration {:.2} %, bones {:.2} mm, pops {:.1}/s (the clips' own {:.1}/s), transitions {:.2}/s, prediction {:.1}/{:.1} mm",
            p.contact_p99_m * 1e3,
            p.slide_mean_mm,
            p.slide_p99_mm,
            p.penetration * 100.0,
            p.bone_error_max_m * 1e3,
            p.pops_per_second,
            m.source_pops_per_second,
            m.transitions_per_second,
            m.prediction_mean_m * 1e3,
            m.prediction_p95_m * 1e3,
        );
        assert!(
            p.contact_p99_m < 0.01,
            "{name}: contact {}",
            p.contact_p99_m
        );
        assert!(
            p.slide_mean_mm < 0.3 && p.slide_p99_mm < 2.0,
            "{name}: slide {} / {}",
            p.slide_mean_mm,
            p.slide_p99_mm
        );
        assert!(
            p.penetration < 0.005,
            "{name}: penetration {}",
            p.penetration
        );
        assert!(
            p.bone_error_max_m < 1e-3,
            "{name}: bones {}",
            p.bone_error_max_m
        );
        // Walking (before it stops at the end), the root's step from frame to frame stays
        // near its neighbours': no frame holds still, none catches up (the speed itself
        // changes smoothly with the path).
        let n = rec.names.len();
        let steps: Vec<f32> = (31..rec.frames)
            .map(|f| {
                let (a, b) = (rec.root[(f - 1) * n], rec.root[f * n]);
                ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
            })
            .collect();
        let mut sorted = steps.clone();
        sorted.sort_by(f32::total_cmp);
        let median = sorted[sorted.len() / 2];
        let moving = steps.iter().rposition(|&s| s > 0.5 * median).unwrap();
        let stalls = (3..moving.saturating_sub(60))
            .filter(|&f| {
                let mut around: Vec<f32> = (f - 3..=f + 3)
                    .filter(|&g| g != f)
                    .map(|g| steps[g])
                    .collect();
                around.sort_by(f32::total_cmp);
                let local = (around[2] + around[3]) / 2.0;
                steps[f] < 0.5 * local || steps[f] > 1.6 * local
            })
            .count();
        println!(
            "  root step median {:.1} mm, {stalls} uneven frames",
            median * 1e3
        );
        assert!(median > 0.01, "{name}: the character does not walk");
        assert_eq!(stalls, 0, "{name}: the root stalls or jumps");
    }
}

/// A bake takes a glTF file's animations one by one (`FILE.glb#Animation`): the robot's
/// walk, run and idle only. The run's long flights (0.46 s, one key of 24 on the ground per
/// foot) are its loop's gait, not a jump: no frame of it is `off_floor`, and on a path at
/// its own speed (the s_curve scaled to the robot's size, at 6 m/s) it runs, feet on the
/// ground, and arrives.
#[test]
fn the_robot_bakes_its_walk_run_and_idle_and_runs_at_its_own_speed() {
    let file = corpus("RobotExpressive.glb");
    let spec = |a: &str| PathBuf::from(format!("{}#{a}", file.display()));
    let inputs = [spec("Walking"), spec("Running"), spec("Idle")];
    let collected = footfall::offline::bake::collect_inputs(&inputs).unwrap();
    assert_eq!(collected.len(), 3);
    // An animation of a file baked whole is baked once, with it.
    let both = footfall::offline::bake::collect_inputs(&[file.clone(), spec("Running")]).unwrap();
    assert_eq!(both, std::slice::from_ref(&file));
    // An animation the file does not have: the error lists those it has.
    let config = footfall::offline::bake::BakeConfig::default();
    let Err(err) = footfall::offline::bake::bake_to_bytes(&[spec("Crawling")], &config, &|| {})
    else {
        panic!("baked an animation the file does not have");
    };
    let err = err.to_string();
    assert!(
        err.contains("no animation \"Crawling\"") && err.contains("Running"),
        "{err}"
    );
    // A file that does not exist is not taken for one.
    let nowhere = PathBuf::from("no/such/robot.glb#Running");
    let err = footfall::offline::bake::collect_inputs(&[nowhere]).unwrap_err();
    assert!(err.to_string().contains("no such file"), "{err}");
    let (bytes, _) = footfall::offline::bake::bake_to_bytes(&collected, &config, &|| {}).unwrap();
    let db = std::sync::Arc::new(footfall::db::Database::from_bytes(&bytes).unwrap());
    let names: Vec<&str> = db
        .clips()
        .iter()
        .map(|c| db.schema().clip_names[c.name.get() as usize].as_str())
        .collect();
    assert_eq!(
        names,
        [
            "RobotExpressive#Idle",
            "RobotExpressive#Running",
            "RobotExpressive#Walking"
        ]
    );
    let run = &db.clips()[1];
    // (The tag is listed only when some frame has it.)
    let off = db
        .schema()
        .tags
        .iter()
        .position(|t| t == "off_floor")
        .map_or(0, |i| 1u64 << i);
    let (first, frames) = (run.first_frame.get() as usize, run.frames.get() as usize);
    let off_frames = db.frame_tags()[first..first + frames]
        .iter()
        .filter(|&&t| t & off != 0)
        .count();
    assert_eq!(off_frames, 0, "the run's frames off the floor");

    let scenarios = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/scenarios");
    let mut scenario = footfall::sim::Scenario::read(&scenarios.join("s_curve.json")).unwrap();
    for c in &mut scenario.characters {
        c.speed = 6.0;
        for p in &mut c.path {
            *p = [p[0] * 2.3, p[1] * 2.3];
        }
    }
    let (rec, m) = run_with_joints(&db, &scenario);
    let p = &m.posed;
    let running = rec
        .played
        .iter()
        .filter(|&&f| (first..first + frames).contains(&(f as usize)))
        .count() as f32
        / rec.played.len() as f32;
    println!(
        "robot run, s_curve x2.3 at 6 m/s: running {:.0} % of frames, contact p99 {:.1} mm, slide {:.2}/{:.2} mm/frame, penetration {:.2} %, stop {:?} m, {} footsteps, prediction {:.0} mm mean",
        running * 100.0,
        p.contact_p99_m * 1e3,
        p.slide_mean_mm,
        p.slide_p99_mm,
        p.penetration * 100.0,
        m.stop_root_max_m,
        m.footsteps.0,
        m.prediction_mean_m * 1e3
    );
    assert!(running > 0.6, "running {running}");
    assert!(rec.arrived.iter().all(|&a| a), "arrived");
    assert!(p.contact_p99_m < 0.01 && p.slide_mean_mm < 0.3 && p.slide_p99_mm < 2.0);
    assert!(p.penetration < 0.005 && p.bone_error_max_m < 1e-3);
}
