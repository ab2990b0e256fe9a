//! The BVH parser and writer from the outside: every quirk the parser must accept, every
//! kind of bad input with the exact place and wording of its error, write → read round
//! trips on random skeletons (proptest) and on every file of the shared corpus.

use std::path::{Path, PathBuf};

use footfall::BvhError;
use footfall::anim::Clip;
use footfall::anim::rotation::Axis;
use footfall::anim::skeleton::{Channel, EndSite, Joint, Skeleton};
use footfall::offline::bvh::{clip_from_channel_values, parse_bvh, parse_bvh_file, to_bvh_string};
use glam::{Quat, Vec3};
use proptest::prelude::*;

// ---------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------

/// What the parser expects of the frame time and the frame count.
const FRAME_TIME: &str = "a frame time from 0.0001 to 10 seconds (10 000 to 0.1 frames per second)";
const FRAME_COUNT: &str = "a frame count (a whole number up to 10 000 000)";

fn parse(text: &str) -> Clip {
    let clip = parse_bvh(text, "<test>").unwrap_or_else(|e| panic!("{e}\n--- text ---\n{text}"));
    // The file reader (which streams the motion) gives the same clip.
    match parse_file(text.as_bytes()) {
        Ok(from_file) => {
            assert_eq!(from_file.skeleton, clip.skeleton);
            assert_eq!(from_file.frame_time, clip.frame_time);
            assert_eq!(
                from_file.local, clip.local,
                "poses read from the file differ"
            );
        }
        Err(e) => panic!("the text parses, the file does not: {e}\n{text}"),
    }
    clip
}

/// Writes `bytes` to a file of its own and parses it with `parse_bvh_file`.
fn parse_file(bytes: &[u8]) -> footfall::Result<Clip> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "footfall-bvh-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("test.bvh");
    std::fs::write(&path, bytes).unwrap();
    let r = parse_bvh_file(&path);
    std::fs::remove_dir_all(&dir).unwrap();
    r
}

fn parse_err(text: &str) -> BvhError {
    let e = match parse_bvh(text, "test.bvh") {
        Ok(_) => panic!("parsed, expected an error:\n{text}"),
        Err(e) => e,
    };
    // The file reader reports the same error at the same place.
    match parse_file(text.as_bytes()) {
        Err(footfall::Error::Bvh(f)) => assert_eq!(
            (f.line, f.column, &f.expected, &f.found),
            (e.line, e.column, &e.expected, &e.found),
            "the file reader's error differs from the text parser's"
        ),
        Err(other) => panic!("the file reader failed otherwise: {other}"),
        Ok(_) => panic!("the file reader parsed what the text parser refused:\n{text}"),
    }
    e
}

/// Asserts the error's place and both halves of its message, and the Display form.
#[track_caller]
fn assert_error(text: &str, line: usize, column: usize, expected: &str, found: &str) {
    let e = parse_err(text);
    assert_eq!(
        (e.line, e.column, e.expected.as_str(), e.found.as_str()),
        (line, column, expected, found),
        "error was: {e}"
    );
    assert_eq!(e.file, "test.bvh");
    assert_eq!(
        e.to_string(),
        format!("test.bvh:{line}:{column}: expected {expected}, found {found}")
    );
}

/// Rotation about one axis by `deg` degrees.
fn axis_rot(axis: Axis, deg: f32) -> Quat {
    Quat::from_axis_angle(axis.unit(), deg.to_radians())
}

/// Largest component difference between two rotations, up to the quaternion's sign.
fn rotation_error(a: Quat, b: Quat) -> f32 {
    let d = |b: Quat| {
        (a - b)
            .to_array()
            .iter()
            .fold(0.0f32, |m, v| m.max(v.abs()))
    };
    d(b).min(d(-b))
}

#[track_caller]
fn assert_rotation(got: Quat, want: Quat, what: &str) {
    let err = rotation_error(got, want);
    assert!(
        err < 1e-5,
        "{what}: rotation {got:?}, expected {want:?} (error {err})"
    );
}

/// A small valid file: 2 joints and an end site, 9 channels, 2 frames (20 lines, LF).
const BASE: &str = "\
HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 10 20 30 40 50 60
4 5 6 11 21 31 41 51 61
";

/// `BASE` with line `n` (1-based) replaced by `with` (which may hold several lines, or be
/// `None` to delete the line).
fn base_with_line(n: usize, with: Option<&str>) -> String {
    let mut lines: Vec<&str> = BASE.lines().collect();
    match with {
        Some(w) => lines[n - 1] = w,
        None => {
            lines.remove(n - 1);
        }
    }
    let mut s = lines.join("\n");
    s.push('\n');
    s
}

fn check_base(clip: &Clip) {
    let s = &clip.skeleton;
    assert_eq!(s.joint_count(), 2);
    assert_eq!(s.joints[0].name, "Hips");
    assert_eq!(s.joints[1].name, "Spine");
    assert_eq!(s.joints[1].parent, Some(0));
    assert_eq!(s.joints[1].offset, Vec3::new(0.0, 10.0, 0.0));
    assert_eq!(
        s.end_sites,
        vec![EndSite {
            parent: 1,
            offset: Vec3::new(0.0, 5.0, 0.0)
        }]
    );
    assert_eq!(clip.frames(), 2);
    assert_eq!(clip.frame_time, 0.0333333);
    assert_eq!(clip.local.translation(0, 1), Vec3::new(4.0, 5.0, 6.0));
    use Axis::*;
    let want = axis_rot(Z, 41.0) * axis_rot(X, 51.0) * axis_rot(Y, 61.0);
    assert_rotation(clip.local.rotation(1, 1), want, "Spine, frame 2");
}

// ---------------------------------------------------------------------------------------
// Quirks the parser must accept
// ---------------------------------------------------------------------------------------

#[test]
fn base_file_parses() {
    check_base(&parse(BASE));
}

#[test]
fn every_rotation_order_mixed_in_one_file_composes_left_to_right() {
    use Axis::*;
    let orders = [
        [X, Y, Z],
        [X, Z, Y],
        [Y, X, Z],
        [Y, Z, X],
        [Z, X, Y],
        [Z, Y, X],
    ];
    let mut text = String::from("HIERARCHY\n");
    for (i, order) in orders.iter().enumerate() {
        let names: Vec<String> = order
            .iter()
            .map(|a| format!("{}rotation", a.letter()))
            .collect();
        let kw = if i == 0 { "ROOT" } else { "JOINT" };
        text += &format!(
            "{kw} j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 3 {}\n",
            names.join(" ")
        );
    }
    text += "End Site\n{\nOFFSET 0 1 0\n}\n";
    text += &"}\n".repeat(orders.len());
    // Two frames, different angles per joint and frame, all three well away from zero.
    let angle = |f: usize, j: usize, k: usize| -> f32 {
        [17.0, -41.0, 73.0][k] + 11.0 * j as f32 - 29.0 * f as f32
    };
    text += "MOTION\nFrames: 2\nFrame Time: 0.01\n";
    for f in 0..2 {
        let row: Vec<String> = (0..orders.len())
            .flat_map(|j| (0..3).map(move |k| angle(f, j, k).to_string()))
            .collect();
        text += &row.join(" ");
        text += "\n";
    }
    let clip = parse(&text);
    for (j, order) in orders.iter().enumerate() {
        let joint = &clip.skeleton.joints[j];
        assert_eq!(
            joint.rotation_order().map(|o| o.0),
            Some(*order),
            "joint {j}"
        );
        assert_eq!(
            joint.channels,
            order
                .iter()
                .map(|&a| Channel::Rotation(a))
                .collect::<Vec<_>>()
        );
        for f in 0..2 {
            // `Zrotation Xrotation Yrotation` means Rz * Rx * Ry, and so on.
            let want = axis_rot(order[0], angle(f, j, 0))
                * axis_rot(order[1], angle(f, j, 1))
                * axis_rot(order[2], angle(f, j, 2));
            let name = clip.skeleton.joints[j].rotation_order().unwrap().name();
            assert_rotation(
                clip.local.rotation(j, f),
                want,
                &format!("{name}, frame {f}"),
            );
            // Joints without position channels keep their OFFSET as translation.
            assert_eq!(clip.local.translation(j, f), Vec3::Y);
        }
    }
}

#[test]
fn three_or_six_channels_on_any_joint_and_positions_replace_the_offset() {
    let text = "\
HIERARCHY
ROOT Root
{
  OFFSET 100 200 300
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT Mid
  {
    OFFSET 1 2 3
    CHANNELS 6 Zposition Xposition Yposition Yrotation Xrotation Zrotation
    JOINT Tip
    {
      OFFSET 4 5 6
      CHANNELS 4 Yposition Xrotation Yrotation Zrotation
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.5
0 0 90   -7 8 9  10 20 30   -50 1 2 3
";
    let clip = parse(text);
    let s = &clip.skeleton;
    assert_eq!(
        s.joints
            .iter()
            .map(|j| j.channels.len())
            .collect::<Vec<_>>(),
        [3, 6, 4]
    );
    assert_eq!(s.channel_count(), 13);
    use Axis::*;
    assert_eq!(
        s.joints[1].channels[..3],
        [
            Channel::Position(Z),
            Channel::Position(X),
            Channel::Position(Y)
        ]
    );
    // Root: rotation only, so the translation is the OFFSET.
    assert_eq!(clip.local.translation(0, 0), Vec3::new(100.0, 200.0, 300.0));
    assert_rotation(clip.local.rotation(0, 0), axis_rot(Y, 90.0), "Root");
    // Mid (non-root, 6 channels): all three components come from the channels.
    assert_eq!(clip.local.translation(1, 0), Vec3::new(8.0, 9.0, -7.0));
    let want = axis_rot(Y, 10.0) * axis_rot(X, 20.0) * axis_rot(Z, 30.0);
    assert_rotation(clip.local.rotation(1, 0), want, "Mid");
    // Tip: only Y is animated; X and Z stay the OFFSET's.
    assert_eq!(clip.local.translation(2, 0), Vec3::new(4.0, -50.0, 6.0));
    let want = axis_rot(X, 1.0) * axis_rot(Y, 2.0) * axis_rot(Z, 3.0);
    assert_rotation(clip.local.rotation(2, 0), want, "Tip");
}

#[test]
fn end_sites_and_leaf_joints_without_them() {
    let text = "\
HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 3 Zrotation Xrotation Yrotation
\tJOINT LeftLeg
\t{
\t\tOFFSET 1 0 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -4 0
\t\t}
\t}
\tJOINT RightLeg
\t{
\t\tOFFSET -1 0 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t}
\tJOINT Head
\t{
\t\tOFFSET 0 3 0
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 1 0
\t\t}
\t}
}
MOTION
Frames: 1
Frame Time: 0.1
0 0 0 0 0 0 0 0 0
";
    let clip = parse(text);
    let s = &clip.skeleton;
    // End sites are not joints.
    assert_eq!(
        s.joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>(),
        ["Hips", "LeftLeg", "RightLeg", "Head"]
    );
    assert_eq!(
        s.joints.iter().map(|j| j.parent).collect::<Vec<_>>(),
        [None, Some(0), Some(0), Some(0)]
    );
    assert_eq!(
        s.end_sites,
        vec![
            EndSite {
                parent: 1,
                offset: Vec3::new(0.0, -4.0, 0.0)
            },
            EndSite {
                parent: 3,
                offset: Vec3::new(0.0, 1.0, 0.0)
            },
        ]
    );
    assert_eq!(
        s.end_sites_of(2).count(),
        0,
        "RightLeg is a leaf without one"
    );
    // A joint without CHANNELS (Head) is fixed at its offset.
    assert!(s.joints[3].channels.is_empty());
    assert_eq!(clip.local.translation(3, 0), Vec3::new(0.0, 3.0, 0.0));
    assert_eq!(clip.local.rotation(3, 0), Quat::IDENTITY);
}

#[test]
fn crlf_lf_and_mixed_line_endings() {
    let lf = parse(BASE);
    let crlf = parse(&BASE.replace('\n', "\r\n"));
    let mixed: String = BASE
        .split_inclusive('\n')
        .enumerate()
        .map(|(i, l)| {
            if i % 2 == 0 {
                l.replace('\n', "\r\n")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(mixed.contains("\r\n") && mixed.contains("}\n"));
    let mixed = parse(&mixed);
    check_base(&lf);
    assert_eq!(crlf, lf);
    assert_eq!(mixed, lf);
}

#[test]
fn tabs_as_separators_everywhere() {
    let text = BASE
        .lines()
        .map(|l| l.replace(' ', "\t \t"))
        .collect::<Vec<_>>()
        .join("\n")
        + "\n";
    assert!(text.contains("OFFSET\t \t0\t \t10"));
    assert!(text.contains("Frame\t \tTime:\t \t0.0333333"));
    // `End Site` and `Frame Time:` are two tokens each, so tabs between them are fine too.
    assert_eq!(parse(&text), parse(BASE));
}

#[test]
fn scientific_notation() {
    let text = base_with_line(8, Some("\t\tOFFSET 1e-05 -2.5E+01 3E2")).replace(
        "1 2 3 10 20 30 40 50 60",
        "1e0 2.5e-3 -3E+2 1E1 2e+01 3.0E1 4e1 5e1 6e1",
    );
    let clip = parse(&text);
    assert_eq!(
        clip.skeleton.joints[1].offset,
        Vec3::new(1e-5, -25.0, 300.0)
    );
    assert_eq!(clip.local.translation(0, 0), Vec3::new(1.0, 0.0025, -300.0));
    use Axis::*;
    let want = axis_rot(Z, 10.0) * axis_rot(X, 20.0) * axis_rot(Y, 30.0);
    assert_rotation(clip.local.rotation(0, 0), want, "root");
}

#[test]
fn numbers_without_a_leading_zero() {
    let text = BASE
        .replace("Frame Time: 0.0333333", "Frame Time: .0083333")
        .replace("4 5 6 11", ".5 -.25 +.125 11");
    let clip = parse(&text);
    assert_eq!(clip.frame_time, 0.0083333);
    assert_eq!(clip.local.translation(0, 1), Vec3::new(0.5, -0.25, 0.125));
}

#[test]
fn utf8_byte_order_mark() {
    let with_bom = format!("\u{feff}{BASE}");
    assert_eq!(parse(&with_bom), parse(BASE));
    // Through the file reader too (the BOM arrives as bytes).
    let dir = std::env::temp_dir().join(format!("footfall-bvh-bom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bom.bvh");
    std::fs::write(&path, with_bom.as_bytes()).unwrap();
    let clip = parse_bvh_file(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(clip.name, "bom");
    check_base(&clip);
}

#[test]
fn no_final_newline() {
    let text = BASE.trim_end();
    assert!(text.ends_with("51 61"));
    check_base(&parse(text));
    check_base(&parse(BASE.replace('\n', "\r\n").trim_end()));
}

#[test]
fn brace_on_the_same_line() {
    let text = "\
HIERARCHY
ROOT Hips {
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine {
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site {
\t\t\tOFFSET 0 5 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 10 20 30 40 50 60
4 5 6 11 21 31 41 51 61
";
    assert_eq!(parse(text), parse(BASE));
    // Attached without a blank too.
    let tight = text.replace("Spine {", "Spine{").replace("Site {", "Site{");
    assert_eq!(parse(&tight), parse(BASE));
}

#[test]
fn joint_names_with_spaces() {
    let text = BASE
        .replace("ROOT Hips", "ROOT Character 1:Hips")
        .replace("JOINT Spine\n\t{", "JOINT Left Up Leg  {");
    let clip = parse(&text);
    assert_eq!(clip.skeleton.joints[0].name, "Character 1:Hips");
    assert_eq!(clip.skeleton.joints[1].name, "Left Up Leg");
    // And they survive the writer.
    let again = parse(&to_bvh_string(&clip, 1.0).unwrap());
    assert_eq!(again.skeleton, clip.skeleton);
}

#[test]
fn frame_header_spellings() {
    // `Frames:85` and `Frame Time:0.1` with the number attached, any case of the keywords.
    let text = BASE
        .replace("Frames: 2", "FRAMES:2")
        .replace("Frame Time: 0.0333333", "frame time:0.0333333");
    check_base(&parse(&text));
}

// ---------------------------------------------------------------------------------------
// Bad input: where the error points and what it says
// ---------------------------------------------------------------------------------------

#[test]
fn error_truncated_motion() {
    // `Frames: 3` but only two frame lines: the error points at the end of the text.
    let text = BASE.replace("Frames: 2", "Frames: 3");
    assert_error(
        &text,
        21,
        1,
        "3 frames (`Frames: 3` on line 17)",
        "end of file after 2 frames (truncated motion)",
    );
    // Without a final newline the end is after the last value of line 20.
    assert_error(
        text.trim_end(),
        20,
        24,
        "3 frames (`Frames: 3` on line 17)",
        "end of file after 2 frames (truncated motion)",
    );
    // No frame at all after the header.
    let header_only: String = BASE.lines().take(18).map(|l| format!("{l}\n")).collect();
    assert_error(
        &header_only,
        19,
        1,
        "2 frames (`Frames: 2` on line 17)",
        "end of file after 0 frames (truncated motion)",
    );
}

#[test]
fn error_too_few_values_on_a_line() {
    let text = base_with_line(20, Some("4 5 6 11 21 31 41 51"));
    assert_error(
        &text,
        20,
        21,
        "9 values in frame 2 (one per channel)",
        "only 8 values before the end of the line",
    );
    // A frame that wraps onto the next line is not accepted either.
    let text = base_with_line(19, Some("1\n2 3 10 20 30 40 50 60"));
    assert_error(
        &text,
        19,
        2,
        "9 values in frame 1 (one per channel)",
        "only 1 value before the end of the line",
    );
}

#[test]
fn error_too_many_values_on_a_line() {
    let text = base_with_line(19, Some("1 2 3 10 20 30 40 50 60 70"));
    assert_error(
        &text,
        19,
        25,
        "9 values in frame 1 (one per channel), then the end of the line",
        "an extra value `70`",
    );
}

#[test]
fn error_unknown_channel_name() {
    let text = base_with_line(9, Some("\t\tCHANNELS 3 Zrotation Wrotation Yrotation"));
    assert_error(
        &text,
        9,
        24,
        "a channel name (Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation)",
        "`Wrotation`",
    );
    // Fewer names than the count: the next keyword is not a channel name.
    let text = base_with_line(9, Some("\t\tCHANNELS 4 Zrotation Xrotation Yrotation"));
    assert_error(
        &text,
        10,
        3,
        "a channel name (Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation)",
        "`End`",
    );
}

#[test]
fn error_more_frame_lines_than_declared() {
    let text = BASE.replace("Frames: 2", "Frames: 1");
    assert_error(
        &text,
        20,
        1,
        "end of motion data after 1 frame (`Frames: 1` on line 17)",
        "a line of values for frame 2",
    );
    // Blank lines between and after frames do not count as frames.
    let text = BASE.replace("60\n4", "60\n\n  \r\n4") + "\n\n";
    check_base(&parse(&text));
}

#[test]
fn error_not_a_number_in_motion() {
    let text = base_with_line(19, Some("1 2 3 10 abc 30 40 50 60"));
    assert_error(&text, 19, 10, "a number (value 5 of frame 1)", "`abc`");
    let text = base_with_line(20, Some("4 5 6 11 21 31 41 51 6,1"));
    assert_error(&text, 20, 22, "a number (value 9 of frame 2)", "`6,1`");
}

#[test]
fn error_not_a_number_in_offset() {
    let text = base_with_line(8, Some("\t\tOFFSET 0 ten 0"));
    assert_error(&text, 8, 12, "an OFFSET y value (a number)", "`ten`");
    // Too few OFFSET values: the next keyword is read as the missing one.
    let text = base_with_line(8, Some("\t\tOFFSET 0 10"));
    assert_error(&text, 9, 3, "an OFFSET z value (a number)", "`CHANNELS`");
}

#[test]
fn error_missing_offset() {
    // Spine without an OFFSET: reported at its closing brace.
    let text = base_with_line(8, None);
    assert_error(
        &text,
        13,
        2,
        "an OFFSET in joint `Spine` (opened on line 6) before its `}`",
        "`}`",
    );
    // An End Site without one.
    let text = base_with_line(12, None);
    assert_error(&text, 12, 3, "an OFFSET in the End Site before `}`", "`}`");
}

#[test]
fn error_missing_motion() {
    let text = base_with_line(16, None);
    assert_error(&text, 16, 1, "`ROOT` or `MOTION`", "`Frames:`");
    // The text ends after the hierarchy.
    let hierarchy_only: String = BASE.lines().take(15).map(|l| format!("{l}\n")).collect();
    assert_error(&hierarchy_only, 16, 1, "`ROOT` or `MOTION`", "end of file");
}

#[test]
fn error_empty_input() {
    assert_error("", 1, 1, "`HIERARCHY`", "end of file");
    assert_error("\u{feff}", 1, 1, "`HIERARCHY`", "end of file");
    assert_error("\r\n\n  \t", 3, 4, "`HIERARCHY`", "end of file");
    assert_error("MOTION\n", 1, 1, "`HIERARCHY`", "`MOTION`");
}

#[test]
fn error_nan_and_inf() {
    let text = base_with_line(19, Some("1 2 3 nan 20 30 40 50 60"));
    assert_error(&text, 19, 7, "a number (value 4 of frame 1)", "`nan`");
    let text = base_with_line(19, Some("1 2 3 10 20 30 inf 50 60"));
    assert_error(&text, 19, 16, "a number (value 7 of frame 1)", "`inf`");
    let text = base_with_line(20, Some("-Infinity 5 6 11 21 31 41 51 61"));
    assert_error(&text, 20, 1, "a number (value 1 of frame 2)", "`-Infinity`");
    // Finite in the text but not as an f32.
    let text = base_with_line(20, Some("4 5 6 11 21 31 41 51 1e39"));
    assert_error(&text, 20, 22, "a number (value 9 of frame 2)", "`1e39`");
    // In an OFFSET and as the frame time.
    let text = base_with_line(8, Some("\t\tOFFSET 0 NaN 0"));
    assert_error(&text, 8, 12, "an OFFSET y value (a number)", "`NaN`");
    let text = base_with_line(18, Some("Frame Time: inf"));
    assert_error(&text, 18, 13, FRAME_TIME, "`inf`");
}

#[test]
fn error_negative_zero_or_out_of_range_frame_time() {
    // 1e-20 used to overflow a smoothing kernel's capacity, 1e-10 to allocate 12 GB, 1e-8
    // to hang; a frame time of a minute is no animation either.
    for bad in [
        "-0.0333333",
        "0",
        "0.0",
        "-0",
        "1e-20",
        "1e-10",
        "1e-8",
        "0.00009",
        "60",
    ] {
        let text = base_with_line(18, Some(&format!("Frame Time: {bad}")));
        assert_error(&text, 18, 13, FRAME_TIME, &format!("`{bad}`"));
    }
}

#[test]
fn error_bad_frames_header() {
    let text = base_with_line(17, Some("Frames: -2"));
    assert_error(&text, 17, 9, FRAME_COUNT, "`-2`");
    let text = base_with_line(17, Some("Frames: 10000001"));
    assert_error(&text, 17, 9, FRAME_COUNT, "`10000001`");
    let text = base_with_line(17, Some("Frame: 2"));
    assert_error(&text, 17, 1, "`Frames:`", "`Frame:`");
    let text = base_with_line(18, Some("Frame Time: 0.0333333 1 2 3"));
    assert_error(
        &text,
        18,
        23,
        "the end of the `Frame Time:` line",
        "`1 2 3`",
    );
}

/// Found by `cargo fuzz` (fuzz/fuzz_targets/parse_bvh.rs): a token after `Frame` whose
/// 5th byte falls inside a multi-byte character made the parser slice a `str` off a
/// character boundary and panic.
#[test]
fn regression_fuzz_multibyte_character_in_frame_time_keyword() {
    for bad in ["Tim\u{fffd}:", "abcd\u{20ac}", "Tim\u{e9}\u{e9}0.1"] {
        let text = base_with_line(18, Some(&format!("Frame {bad}")));
        assert_error(&text, 18, 7, "`Time:`", &format!("`{bad}`"));
    }
}

/// Found by `cargo fuzz`: `JOINT Spine {{` parses as a joint named `Spine {`, which the
/// writer wrote as `JOINT Spine {` + `{`, text that no longer parses. The writer now
/// refuses names that would not read back.
#[test]
fn regression_fuzz_writer_refuses_names_that_do_not_read_back() {
    let clip = parse(&BASE.replace("JOINT Spine\n\t{", "JOINT Spine {{"));
    assert_eq!(clip.skeleton.joints[1].name, "Spine {");
    let err = to_bvh_string(&clip, 1.0).unwrap_err();
    assert!(matches!(err, footfall::Error::Unsupported(_)), "{err}");
    for bad in ["", " Hips", "Hips ", "a\nb", "}", "Hips{"] {
        let mut clip = parse(BASE);
        clip.skeleton.joints[0].name = bad.to_string();
        assert!(
            matches!(
                to_bvh_string(&clip, 1.0),
                Err(footfall::Error::Unsupported(_))
            ),
            "{bad:?}"
        );
    }
}

#[test]
fn writer_refuses_values_that_would_not_read_back() {
    // 3e38 is a finite f32, but not once written in centimetres.
    let clip = parse(&base_with_line(19, Some("3e38 2 3 10 20 30 40 50 60")));
    let err = to_bvh_string(&clip, 0.01).unwrap_err();
    assert!(matches!(err, footfall::Error::Unsupported(_)), "{err}");
    assert!(to_bvh_string(&clip, 1.0).is_ok());
    let mut clip = parse(BASE);
    clip.skeleton.end_sites[0].offset.x = 1e38;
    assert!(matches!(
        to_bvh_string(&clip, 0.01),
        Err(footfall::Error::Unsupported(_))
    ));
    let mut clip = parse(BASE);
    clip.frame_time = 0.0;
    assert!(matches!(
        to_bvh_string(&clip, 1.0),
        Err(footfall::Error::Unsupported(_))
    ));
}

// ---------------------------------------------------------------------------------------
// Write → read round trips
// ---------------------------------------------------------------------------------------

const ORDERS: [[Axis; 3]; 6] = {
    use Axis::*;
    [
        [X, Y, Z],
        [X, Z, Y],
        [Y, X, Z],
        [Y, Z, X],
        [Z, X, Y],
        [Z, Y, X],
    ]
};

/// Compares two clips: skeletons and frame time exactly, rotations up to sign within
/// `rot_tol`, translations within `abs_tol + rel_tol·|t|`.
fn compare_clips(
    got: &Clip,
    want: &Clip,
    rot_tol: f32,
    abs_tol: f32,
    rel_tol: f32,
) -> Result<(), String> {
    if got.frame_time != want.frame_time {
        return Err(format!(
            "frame time {} became {}",
            want.frame_time, got.frame_time
        ));
    }
    if got.frames() != want.frames() {
        return Err(format!("{} frames became {}", want.frames(), got.frames()));
    }
    let close = |a: f32, b: f32| (a - b).abs() <= abs_tol + rel_tol * a.abs().max(b.abs());
    let (gs, ws) = (&got.skeleton, &want.skeleton);
    let same_shape = gs.joint_count() == ws.joint_count()
        && gs.end_sites.len() == ws.end_sites.len()
        && gs
            .joints
            .iter()
            .zip(&ws.joints)
            .all(|(g, w)| g.name == w.name && g.parent == w.parent && g.channels == w.channels)
        && gs
            .end_sites
            .iter()
            .zip(&ws.end_sites)
            .all(|(g, w)| g.parent == w.parent);
    if !same_shape {
        return Err(format!("skeleton changed:\n{gs:#?}\nexpected\n{ws:#?}"));
    }
    let offsets = gs
        .joints
        .iter()
        .map(|j| j.offset)
        .chain(gs.end_sites.iter().map(|e| e.offset))
        .zip(
            ws.joints
                .iter()
                .map(|j| j.offset)
                .chain(ws.end_sites.iter().map(|e| e.offset)),
        );
    for (i, (g, w)) in offsets.enumerate() {
        let exact = rel_tol == 0.0;
        let ok = if exact {
            g == w
        } else {
            (0..3).all(|k| close(g[k], w[k]))
        };
        if !ok {
            return Err(format!("offset {i}: {w:?} became {g:?}"));
        }
    }
    for f in 0..want.frames() {
        for j in 0..ws.joint_count() {
            let (gq, wq) = (got.local.rotation(j, f), want.local.rotation(j, f));
            let err = rotation_error(gq, wq);
            if err > rot_tol {
                return Err(format!(
                    "joint {j} `{}` frame {f}: rotation {wq:?} became {gq:?} (error {err})",
                    ws.joints[j].name
                ));
            }
            let (gt, wt) = (got.local.translation(j, f), want.local.translation(j, f));
            if !(0..3).all(|k| close(gt[k], wt[k])) {
                return Err(format!(
                    "joint {j} `{}` frame {f}: translation {wt:?} became {gt:?}",
                    ws.joints[j].name
                ));
            }
        }
    }
    Ok(())
}

/// What the generator draws for one joint.
#[derive(Debug, Clone)]
struct JointSpec {
    name: String,
    /// Picks the parent among the joints on the path from the root to the previous joint.
    parent_pick: usize,
    rotation_order: usize,
    /// `Some(order)`: 6 channels, 3 positions in this order (an index into ORDERS) first.
    positions: Option<usize>,
    offset: [f32; 3],
}

fn joint_spec() -> impl Strategy<Value = JointSpec> {
    (
        "[A-Za-z_][A-Za-z0-9_:.]{0,8}( [A-Za-z0-9_]{1,5}){0,2}",
        any::<usize>(),
        0..6usize,
        proptest::option::of(0..6usize),
        [-100.0f32..100.0, -100.0f32..100.0, -100.0f32..100.0],
    )
        .prop_map(
            |(name, parent_pick, rotation_order, positions, offset)| JointSpec {
                name,
                parent_pick,
                rotation_order,
                positions,
                offset,
            },
        )
}

/// A skeleton in depth-first order (each joint's parent is on the path from the root to
/// the joint before it), with end sites sorted by parent as the parser leaves them.
fn build_skeleton(specs: &[JointSpec], sites: &[(usize, [f32; 3])]) -> Skeleton {
    let mut joints = Vec::new();
    let mut path: Vec<usize> = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let parent = if i == 0 {
            None
        } else {
            let keep = spec.parent_pick % path.len() + 1;
            path.truncate(keep);
            path.last().copied()
        };
        path.push(i);
        let mut channels = Vec::new();
        if let Some(p) = spec.positions {
            channels.extend(ORDERS[p].iter().map(|&a| Channel::Position(a)));
        }
        channels.extend(
            ORDERS[spec.rotation_order]
                .iter()
                .map(|&a| Channel::Rotation(a)),
        );
        // Joint names are unique in a BVH file (the parser refuses a repeated one).
        let mut name = spec.name.clone();
        while joints.iter().any(|j: &Joint| j.name == name) {
            name = format!("{name}_{i}");
        }
        joints.push(Joint {
            name,
            parent,
            offset: Vec3::from_array(spec.offset),
            channels,
        });
    }
    let mut end_sites: Vec<EndSite> = sites
        .iter()
        .map(|&(p, o)| EndSite {
            parent: p % specs.len(),
            offset: Vec3::from_array(o),
        })
        .collect();
    end_sites.sort_by_key(|e| e.parent);
    Skeleton { joints, end_sites }
}

/// A random clip as `clip_from_channel_values` builds it: skeleton, frame time and raw
/// channel values (degrees for rotations).
fn random_clip(position_range: f32) -> impl Strategy<Value = Generated> {
    (
        proptest::collection::vec(joint_spec(), 1..=12),
        proptest::collection::vec(
            (
                any::<usize>(),
                [-50.0f32..50.0, -50.0f32..50.0, -50.0f32..50.0],
            ),
            0..6,
        ),
        1..=8usize,
        prop_oneof![1e-4f64..0.1, 0.1f64..10.0],
    )
        .prop_flat_map(move |(specs, sites, frames, frame_time)| {
            let skeleton = build_skeleton(&specs, &sites);
            let n = frames * skeleton.channel_count();
            (
                Just(skeleton),
                Just(frames),
                Just(frame_time),
                proptest::collection::vec(-180.0f32..=180.0, n),
                proptest::collection::vec(-position_range..position_range, n),
            )
        })
        .prop_map(|(skeleton, frames, frame_time, angles, positions)| {
            let channels: Vec<Channel> = skeleton
                .joints
                .iter()
                .flat_map(|j| j.channels.iter().copied())
                .collect();
            let values: Vec<f32> = (0..frames * channels.len())
                .map(|i| match channels[i % channels.len()] {
                    Channel::Rotation(_) => angles[i],
                    Channel::Position(_) => positions[i],
                })
                .collect();
            Generated(clip_from_channel_values(
                skeleton, frame_time, frames, &values,
            ))
        })
}

/// Middle angles at and near ±90° (gimbal lock), where the first and last angles are not
/// determined by the rotation alone: the written angles must still compose to it.
#[test]
fn round_trip_at_and_near_gimbal_lock() {
    let middles = [
        90.0f32, -90.0, 89.99, 90.01, -89.99, 89.9999, 90.0001, -90.0001, 89.99999, 270.0, -270.0,
        0.0, 180.0,
    ];
    let outers = [0.0f32, 30.0, -150.0, 179.9, 45.0];
    for (o, order) in ORDERS.iter().enumerate() {
        let skeleton = Skeleton {
            joints: vec![Joint {
                name: format!("j{o}"),
                parent: None,
                offset: Vec3::ZERO,
                channels: order.iter().map(|&a| Channel::Rotation(a)).collect(),
            }],
            end_sites: vec![],
        };
        let mut values = Vec::new();
        for &b in &middles {
            for &a in &outers {
                for &c in &outers {
                    values.extend([a, b, -c]);
                }
            }
        }
        let frames = values.len() / 3;
        let clip = clip_from_channel_values(skeleton, 0.1, frames, &values);
        let again = parse(&to_bvh_string(&clip, 1.0).unwrap());
        compare_clips(&again, &clip, 1e-5, 0.0, 0.0).unwrap();
    }
}

/// A generated clip, shown in failure reports as the BVH text the writer makes of it.
#[derive(Clone)]
struct Generated(Clip);

impl std::fmt::Debug for Generated {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match to_bvh_string(&self.0, 1.0) {
            Ok(text) => write!(f, "\n{text}"),
            Err(e) => write!(f, "{:?} (not writable: {e})", self.0),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn write_then_read_is_the_identity(Generated(clip) in random_clip(1000.0)) {
        let text = to_bvh_string(&clip, 1.0).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let again = parse_bvh(&text, "<written>")
            .map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(&again.skeleton, &clip.skeleton);
        compare_clips(&again, &clip, 1e-4, 1e-4, 0.0).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn write_in_centimetres_then_read_and_scale_back(Generated(clip) in random_clip(10.0)) {
        let text = to_bvh_string(&clip, 0.01).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut again = parse_bvh(&text, "<written>")
            .map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        again.scale(0.01);
        compare_clips(&again, &clip, 1e-4, 1e-6, 1e-5).map_err(TestCaseError::fail)?;
    }
}

// ---------------------------------------------------------------------------------------
// The shared corpus
// ---------------------------------------------------------------------------------------

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpus")
}

fn bvh_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            bvh_files(&p, out);
        } else if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")) {
            out.push(p);
        }
    }
}

#[test]
fn every_corpus_file_parses_writes_and_parses_back_the_same() {
    let mut files = Vec::new();
    bvh_files(&corpus_dir(), &mut files);
    assert!(files.len() >= 268, "found {} BVH files", files.len());
    let mut failures = Vec::new();
    for path in &files {
        let name = path.strip_prefix(corpus_dir()).unwrap().display();
        let clip = match parse_bvh_file(path) {
            Ok(c) => c,
            Err(e) => {
                failures.push(format!("{name}: {e}"));
                continue;
            }
        };
        let text = match to_bvh_string(&clip, 1.0) {
            Ok(t) => t,
            Err(e) => {
                failures.push(format!("{name}: writing: {e}"));
                continue;
            }
        };
        match parse_bvh(&text, "<written>") {
            Ok(again) => {
                if let Err(e) = compare_clips(&again, &clip, 1e-4, 1e-4, 0.0) {
                    failures.push(format!("{name}: {e}"));
                }
            }
            Err(e) => failures.push(format!("{name}: re-parsing: {e}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} files failed:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}

#[test]
fn error_repeated_joint_name_or_channel() {
    // Line 6 is `\tJOINT Spine`: named like the root.
    let text = base_with_line(6, Some("\tJOINT Hips"));
    assert_error(
        &text,
        6,
        2,
        "a joint name not used before",
        "`Hips` again (joint 0, opened on line 2)",
    );
    // Line 9 is the Spine's CHANNELS: Zrotation twice.
    let text = base_with_line(9, Some("\t\tCHANNELS 3 Zrotation Xrotation Zrotation"));
    assert_error(
        &text,
        9,
        34,
        "a channel this joint does not have yet",
        "`Zrotation`",
    );
}

#[test]
fn error_offset_out_of_range() {
    // Finite but absurd: a -1e38 OFFSET used to turn a biped into a quadruped.
    let text = base_with_line(8, Some("\t\tOFFSET 0 -1e38 0"));
    let e = parse_err(&text);
    assert_eq!(
        (e.line, e.expected.as_str()),
        (8, "OFFSET values within ±1000000 file units"),
        "{e}"
    );
}

#[test]
fn an_invalid_byte_in_the_motion_is_an_error_at_its_line_and_column() {
    // The file reader streams the motion block line by line: a byte that is not UTF-8 there
    // is reported where it is, as when the whole file is read.
    let mut bytes = BASE.as_bytes().to_vec();
    let line = BASE.lines().position(|l| l.starts_with("1 2 3")).unwrap();
    let at = BASE.lines().take(line).map(|l| l.len() + 1).sum::<usize>() + 4;
    bytes[at] = 0xff;
    match parse_file(&bytes) {
        Err(footfall::Error::Bvh(e)) => {
            assert_eq!((e.line, e.column), (line + 1, 5), "{e}");
            assert_eq!(e.expected, "UTF-8 (or ASCII) text");
        }
        other => panic!("expected a BVH error, got {other:?}"),
    }
}
