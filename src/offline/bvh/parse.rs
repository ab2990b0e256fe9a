//! The BVH parser.

use std::path::Path;

use glam::{Quat, Vec3};

use crate::anim::Clip;
use crate::anim::poses::PoseColumns;
use crate::anim::rotation::compose_axis_angles;
use crate::anim::skeleton::{Channel, EndSite, Joint, Skeleton};
use crate::error::{BvhError, Error, Result};

/// Reads and parses a BVH file. Lengths are in file units.
///
/// The motion block is streamed: its lines are read one at a time and turned into poses as
/// they come, so the file is never held in memory whole (peak memory is the clip's poses,
/// about as large as the file's motion text). A file whose header does not end on its
/// `Frame Time:` line, or that fails to parse, is read whole and parsed as text, for the
/// same result and the same error.
pub fn parse_bvh_file(path: &Path) -> Result<Clip> {
    let file = path.display().to_string();
    let mut clip = match stream_bvh_file(path, &file)? {
        Some(clip) => clip,
        None => {
            let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
            let text = std::str::from_utf8(&bytes).map_err(|e| {
                let (line, column) = line_col_of_byte(&bytes, e.valid_up_to());
                BvhError {
                    file: file.clone(),
                    line,
                    column,
                    expected: "UTF-8 (or ASCII) text".into(),
                    found: "an invalid byte".into(),
                }
            })?;
            parse_bvh(text, &file)?
        }
    };
    clip.name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(clip)
}

/// The most header (hierarchy and motion header) text the streaming reader collects
/// before it gives up and reads the file whole.
const MAX_STREAMED_HEADER: usize = 16 << 20;

/// Streams a BVH file: the header as text, then the motion lines one at a time. `None`
/// when the header cannot be parsed this way (the caller parses the whole text, for the
/// exact error).
fn stream_bvh_file(path: &Path, file: &str) -> Result<Option<Clip>> {
    use std::io::BufRead;
    let io = |e| Error::io(path, e);
    let handle = std::fs::File::open(path).map_err(io)?;
    let size = handle.metadata().map_err(io)?.len() as usize;
    let mut reader = std::io::BufReader::with_capacity(1 << 20, handle);
    let mut buf = Vec::new();
    // The header: every line up to and including the `Frame Time:` line.
    let mut head = String::new();
    let mut read = 0usize;
    loop {
        buf.clear();
        let n = reader.read_until(b'\n', &mut buf).map_err(io)?;
        if n == 0 || head.len() > MAX_STREAMED_HEADER {
            return Ok(None);
        }
        read += n;
        let Ok(line) = std::str::from_utf8(&buf) else {
            return Ok(None);
        };
        head.push_str(line);
        let words: Vec<&str> = line.split_ascii_whitespace().take(2).collect();
        if words.len() == 2
            && words[0].eq_ignore_ascii_case("frame")
            && words[1]
                .get(..5)
                .is_some_and(|w| w.eq_ignore_ascii_case("time:"))
        {
            break;
        }
    }
    let text = head.strip_prefix('\u{feff}').unwrap_or(&head);
    let mut cur = Cursor::new(text, file);
    let Ok(skeleton) = parse_hierarchy(&mut cur) else {
        return Ok(None);
    };
    let Ok((frames, frames_line, frame_time)) = parse_motion_header(&mut cur) else {
        return Ok(None);
    };
    if !cur.rest_of_line().text.is_empty() {
        return Ok(None);
    }
    let mut motion = MotionReader::new(&skeleton, frames, frames_line, file, size - read.min(size));
    // The header's last line (the frame time's) ends at its newline; the motion starts on
    // the next line.
    let mut line_no = cur.line + 1;
    let mut last = String::new();
    loop {
        buf.clear();
        let n = reader.read_until(b'\n', &mut buf).map_err(io)?;
        if n == 0 {
            break;
        }
        let text = match std::str::from_utf8(&buf) {
            Ok(t) => t,
            Err(e) => {
                let column = String::from_utf8_lossy(&buf[..e.valid_up_to()])
                    .chars()
                    .count()
                    + 1;
                return Err(BvhError {
                    file: file.to_string(),
                    line: line_no,
                    column,
                    expected: "UTF-8 (or ASCII) text".into(),
                    found: "an invalid byte".into(),
                }
                .into());
            }
        };
        let ends = text.ends_with('\n');
        let line = text.strip_suffix('\n').unwrap_or(text);
        let line = line.strip_suffix('\r').unwrap_or(line);
        motion.line(line_no, line)?;
        if ends {
            line_no += 1;
            last.clear();
        } else {
            last.clear();
            last.push_str(line);
        }
    }
    let local = motion.finish(line_no, last.chars().count() + 1)?;
    Ok(Some(Clip {
        name: String::new(),
        skeleton,
        frame_time,
        local,
    }))
}

fn line_col_of_byte(bytes: &[u8], at: usize) -> (usize, usize) {
    let before = &bytes[..at];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    (line, at - start + 1)
}

/// Parses BVH text. `file` names the source in error messages. Lengths are in file units;
/// the clip's name is empty.
pub fn parse_bvh(text: &str, file: &str) -> Result<Clip, BvhError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut cur = Cursor::new(text, file);
    let skeleton = parse_hierarchy(&mut cur)?;
    let (frames, frames_line, frame_time) = parse_motion_header(&mut cur)?;
    let local = parse_frames(&mut cur, &skeleton, frames, frames_line)?;
    Ok(Clip {
        name: String::new(),
        skeleton,
        frame_time,
        local,
    })
}

/// Builds a clip from raw channel values (`frames × channel_count`, frame-major, in file
/// order; rotations in degrees). The BVH parser ends here, and so can any code that has
/// channel data.
///
/// # Panics
/// If `values` is shorter than `frames × skeleton.channel_count()`.
pub fn clip_from_channel_values(
    skeleton: Skeleton,
    frame_time: f64,
    frames: usize,
    values: &[f32],
) -> Clip {
    let channels = skeleton.channel_count();
    assert!(
        values.len() >= frames * channels,
        "not enough channel values"
    );
    let mut local = PoseColumns::identity(skeleton.joint_count(), frames);
    for f in 0..frames {
        set_frame(
            &skeleton,
            &mut local,
            f,
            &values[f * channels..(f + 1) * channels],
        );
    }
    Clip {
        name: String::new(),
        skeleton,
        frame_time,
        local,
    }
}

/// Frame `f` of `local` from one frame's channel values (file order, degrees).
fn set_frame(skeleton: &Skeleton, local: &mut PoseColumns, f: usize, row: &[f32]) {
    let mut first = 0;
    for (j, joint) in skeleton.joints.iter().enumerate() {
        let values = &row[first..first + joint.channels.len()];
        let mut t = joint.offset;
        for (c, &v) in joint.channels.iter().zip(values) {
            if let Channel::Position(a) = *c {
                t[a.index()] = v;
            }
        }
        let q = compose_axis_angles(joint.channels.iter().zip(values).filter_map(
            |(c, &v)| match *c {
                Channel::Rotation(a) => Some((a, v)),
                Channel::Position(_) => None,
            },
        ));
        local.set(j, f, normalize_or_identity(q), t);
        first += joint.channels.len();
    }
}

fn normalize_or_identity(q: Quat) -> Quat {
    let n = q.length();
    if n.is_finite() && n > 0.0 {
        q / n
    } else {
        Quat::IDENTITY
    }
}

/// A whitespace-separated token and where it starts.
#[derive(Debug, Clone, Copy)]
struct Token<'a> {
    text: &'a str,
    line: usize,
    column: usize,
}

/// Walks the text token by token, tracking lines and columns.
struct Cursor<'a> {
    text: &'a str,
    file: &'a str,
    pos: usize,
    line: usize,
    line_start: usize,
}

impl<'a> Cursor<'a> {
    fn new(text: &'a str, file: &'a str) -> Self {
        Cursor {
            text,
            file,
            pos: 0,
            line: 1,
            line_start: 0,
        }
    }

    fn column_at(&self, pos: usize) -> usize {
        self.text[self.line_start..pos].chars().count() + 1
    }

    fn skip_whitespace(&mut self) {
        let bytes = self.text.as_bytes();
        while self.pos < bytes.len() {
            match bytes[self.pos] {
                b'\n' => {
                    self.pos += 1;
                    self.line += 1;
                    self.line_start = self.pos;
                }
                b' ' | b'\t' | b'\r' | 0x0b | 0x0c => self.pos += 1,
                _ => break,
            }
        }
    }

    fn next_token(&mut self) -> Option<Token<'a>> {
        self.skip_whitespace();
        if self.pos >= self.text.len() {
            return None;
        }
        let start = self.pos;
        let bytes = self.text.as_bytes();
        while self.pos < bytes.len() && !bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        Some(Token {
            text: &self.text[start..self.pos],
            line: self.line,
            column: self.column_at(start),
        })
    }

    /// The rest of the current line after leading blanks, without the line ending. Does not
    /// move past the newline.
    fn rest_of_line(&mut self) -> Token<'a> {
        let bytes = self.text.as_bytes();
        while self.pos < bytes.len() && matches!(bytes[self.pos], b' ' | b'\t') {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < bytes.len() && bytes[self.pos] != b'\n' {
            self.pos += 1;
        }
        Token {
            text: self.text[start..self.pos].trim_end(),
            line: self.line,
            column: self.column_at(start),
        }
    }

    fn eof_error(&self, expected: impl Into<String>) -> BvhError {
        BvhError {
            file: self.file.to_string(),
            line: self.line,
            column: self.column_at(self.pos.min(self.text.len())),
            expected: expected.into(),
            found: "end of file".into(),
        }
    }

    fn error(&self, at: Token<'_>, expected: impl Into<String>) -> BvhError {
        error_at(self.file, at.line, at.column, expected, describe(at.text))
    }

    fn expect_token(&mut self, expected: &str) -> Result<Token<'a>, BvhError> {
        self.next_token().ok_or_else(|| self.eof_error(expected))
    }

    fn expect_keyword(&mut self, keyword: &str) -> Result<Token<'a>, BvhError> {
        let t = self.expect_token(&format!("`{keyword}`"))?;
        if t.text.eq_ignore_ascii_case(keyword) {
            Ok(t)
        } else {
            Err(self.error(t, format!("`{keyword}`")))
        }
    }

    fn expect_number(&mut self, what: &str) -> Result<f32, BvhError> {
        let t = self.expect_token(what)?;
        parse_number(t.text).ok_or_else(|| self.error(t, what))
    }
}

/// The shortest frame time a BVH file may give, seconds (10 000 frames per second).
pub const MIN_FRAME_TIME: f64 = 1e-4;
/// The longest, seconds (0.1 frames per second).
pub const MAX_FRAME_TIME: f64 = 10.0;
/// The largest OFFSET component a BVH file may give, file units (10 km in centimetres).
pub const MAX_OFFSET: f32 = 1e6;
/// The most frames a BVH file may hold.
pub const MAX_FRAMES: usize = 10_000_000;

fn error_at(
    file: &str,
    line: usize,
    column: usize,
    expected: impl Into<String>,
    found: String,
) -> BvhError {
    BvhError {
        file: file.to_string(),
        line,
        column,
        expected: expected.into(),
        found,
    }
}

fn describe(text: &str) -> String {
    let mut s: String = text.chars().take(40).collect();
    if text.chars().count() > 40 {
        s.push('…');
    }
    format!("`{s}`")
}

/// `1 frame`, `2 frames`.
fn count(n: usize, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}

/// A finite number in any notation Rust accepts for `f32` (`1`, `-0.5`, `.0083`, `1e-05`).
fn parse_number(s: &str) -> Option<f32> {
    s.parse::<f32>().ok().filter(|v| v.is_finite())
}

/// Deepest joint nesting accepted (protects the parser from pathological input).
const MAX_DEPTH: usize = 1000;

fn parse_hierarchy(cur: &mut Cursor<'_>) -> Result<Skeleton, BvhError> {
    cur.expect_keyword("HIERARCHY")?;
    let mut skeleton = Skeleton::default();
    // Open blocks: Some(joint index) for joints, None for an End Site.
    let mut stack: Vec<Option<usize>> = Vec::new();
    // Per joint: whether OFFSET has been seen, and the token that opened it.
    let mut has_offset: Vec<bool> = Vec::new();
    let mut opened_at: Vec<Token<'_>> = Vec::new();
    let mut end_site_offset: Option<Vec3> = None;

    loop {
        let expected_here = if stack.is_empty() {
            if skeleton.joints.is_empty() {
                "`ROOT`"
            } else {
                "`ROOT` or `MOTION`"
            }
        } else {
            "`JOINT`, `End Site`, `OFFSET`, `CHANNELS` or `}`"
        };
        let t = cur.expect_token(expected_here)?;
        let word = t.text;
        if stack.is_empty() {
            if word.eq_ignore_ascii_case("MOTION") && !skeleton.joints.is_empty() {
                break;
            }
            if !word.eq_ignore_ascii_case("ROOT") {
                return Err(cur.error(t, expected_here));
            }
        }
        if word.eq_ignore_ascii_case("ROOT") || word.eq_ignore_ascii_case("JOINT") {
            if word.eq_ignore_ascii_case("ROOT") && !stack.is_empty() {
                return Err(cur.error(t, "`JOINT` (ROOT only at the top level)"));
            }
            let parent = match stack.last() {
                None => None,
                Some(Some(p)) => Some(*p),
                Some(None) => return Err(cur.error(t, "`OFFSET` or `}` inside an End Site")),
            };
            if stack.len() >= MAX_DEPTH {
                return Err(cur.error(t, format!("at most {MAX_DEPTH} nested joints")));
            }
            let name_line = t.line;
            let name = parse_name(cur, "a joint name")?;
            if let Some(k) = skeleton.joints.iter().position(|j| j.name == name) {
                return Err(error_at(
                    cur.file,
                    name_line,
                    t.column,
                    "a joint name not used before",
                    format!(
                        "`{name}` again (joint {k}, opened on line {})",
                        opened_at[k].line
                    ),
                ));
            }
            skeleton.joints.push(Joint {
                name,
                parent,
                offset: Vec3::ZERO,
                channels: Vec::new(),
            });
            has_offset.push(false);
            opened_at.push(t);
            stack.push(Some(skeleton.joints.len() - 1));
        } else if word.eq_ignore_ascii_case("End") {
            let Some(&Some(parent)) = stack.last() else {
                return Err(cur.error(t, "`OFFSET` or `}` inside an End Site"));
            };
            let site = cur.expect_token("`Site`")?;
            let site_text = site.text.strip_suffix('{');
            let brace_attached = site_text.is_some();
            let site_word = site_text.unwrap_or(site.text);
            if !site_word.eq_ignore_ascii_case("Site") {
                return Err(cur.error(site, "`Site` after `End`"));
            }
            if !brace_attached {
                cur.expect_keyword("{")?;
            }
            skeleton.end_sites.push(EndSite {
                parent,
                offset: Vec3::ZERO,
            });
            end_site_offset = None;
            stack.push(None);
        } else if word.eq_ignore_ascii_case("OFFSET") {
            let v = Vec3::new(
                cur.expect_number("an OFFSET x value (a number)")?,
                cur.expect_number("an OFFSET y value (a number)")?,
                cur.expect_number("an OFFSET z value (a number)")?,
            );
            if v.abs().max_element() > MAX_OFFSET {
                return Err(error_at(
                    cur.file,
                    t.line,
                    t.column,
                    "OFFSET values within ±1000000 file units",
                    format!("OFFSET {} {} {}", v.x, v.y, v.z),
                ));
            }
            match stack.last() {
                Some(Some(j)) => {
                    if has_offset[*j] {
                        return Err(cur.error(t, "one OFFSET per joint"));
                    }
                    skeleton.joints[*j].offset = v;
                    has_offset[*j] = true;
                }
                Some(None) => {
                    end_site_offset = Some(v);
                    skeleton.end_sites.last_mut().expect("end site open").offset = v;
                }
                None => unreachable!("top level handled above"),
            }
        } else if word.eq_ignore_ascii_case("CHANNELS") {
            let Some(&Some(j)) = stack.last() else {
                return Err(cur.error(t, "`OFFSET` or `}` inside an End Site"));
            };
            if !skeleton.joints[j].channels.is_empty() {
                return Err(cur.error(t, "one CHANNELS line per joint"));
            }
            let nt = cur.expect_token("a channel count")?;
            let n: usize = nt
                .text
                .parse()
                .ok()
                .filter(|&n| n <= 64)
                .ok_or_else(|| cur.error(nt, "a channel count (0 to 64)"))?;
            for _ in 0..n {
                let ct = cur.expect_token(
                    "a channel name (Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation)",
                )?;
                let ch = Channel::from_bvh_name(ct.text).ok_or_else(|| {
                    cur.error(
                        ct,
                        "a channel name (Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation)",
                    )
                })?;
                if skeleton.joints[j].channels.contains(&ch) {
                    return Err(cur.error(ct, "a channel this joint does not have yet"));
                }
                skeleton.joints[j].channels.push(ch);
            }
        } else if word == "}" {
            match stack.pop() {
                Some(Some(j)) => {
                    if !has_offset[j] {
                        return Err(cur.error(
                            t,
                            format!(
                                "an OFFSET in joint `{}` (opened on line {}) before its `}}`",
                                skeleton.joints[j].name, opened_at[j].line
                            ),
                        ));
                    }
                }
                Some(None) => {
                    if end_site_offset.is_none() {
                        return Err(cur.error(t, "an OFFSET in the End Site before `}`"));
                    }
                }
                None => unreachable!("top level handled above"),
            }
        } else {
            let expected = if matches!(stack.last(), Some(None)) {
                "`OFFSET` or `}` inside an End Site"
            } else {
                expected_here
            };
            return Err(cur.error(t, expected));
        }
    }

    if skeleton.channel_count() == 0 {
        return Err(cur.error(
            opened_at[0],
            "at least one joint with CHANNELS (the skeleton animates nothing)",
        ));
    }
    // One canonical order for end sites: by parent joint (stable), as the writer emits them.
    skeleton.end_sites.sort_by_key(|e| e.parent);
    Ok(skeleton)
}

/// A joint name: the rest of the line, with an attached `{` allowed (`JOINT Hips {`).
fn parse_name(cur: &mut Cursor<'_>, what: &str) -> Result<String, BvhError> {
    let t = cur.rest_of_line();
    let (name, brace) = match t.text.strip_suffix('{') {
        Some(n) => (n.trim_end(), true),
        None => (t.text, false),
    };
    if name.is_empty() || name == "}" {
        return Err(if t.text.is_empty() {
            error_at(cur.file, t.line, t.column, what, "end of line".into())
        } else {
            cur.error(t, what)
        });
    }
    if !brace {
        cur.expect_keyword("{")?;
    }
    Ok(name.to_string())
}

fn parse_motion_header(cur: &mut Cursor<'_>) -> Result<(usize, usize, f64), BvhError> {
    // `Frames:` then the count (also accepted: `Frames:85`).
    let t = cur.expect_token("`Frames:`")?;
    let lower = t.text.to_ascii_lowercase();
    let count_tok = if lower == "frames:" {
        cur.expect_token("a frame count")?
    } else if let Some(rest) = lower.strip_prefix("frames:") {
        Token {
            text: &t.text[t.text.len() - rest.len()..],
            line: t.line,
            column: t.column + 7,
        }
    } else {
        return Err(cur.error(t, "`Frames:`"));
    };
    let frames: usize = count_tok
        .text
        .parse()
        .ok()
        .filter(|&n: &usize| n <= MAX_FRAMES)
        .ok_or_else(|| cur.error(count_tok, "a frame count (a whole number up to 10 000 000)"))?;
    let frames_line = count_tok.line;

    cur.expect_keyword("Frame")?;
    let t = cur.expect_token("`Time:`")?;
    let time_tok = if t.text.eq_ignore_ascii_case("Time:") {
        cur.expect_token("the frame time in seconds")?
    } else if t.text.len() > 5
        && t.text
            .get(..5)
            .is_some_and(|p| p.eq_ignore_ascii_case("Time:"))
    {
        Token {
            text: &t.text[5..],
            line: t.line,
            column: t.column + 5,
        }
    } else {
        return Err(cur.error(t, "`Time:`"));
    };
    let frame_time: f64 = time_tok
        .text
        .parse()
        .ok()
        .filter(|v: &f64| (MIN_FRAME_TIME..=MAX_FRAME_TIME).contains(v))
        .ok_or_else(|| {
            cur.error(
                time_tok,
                "a frame time from 0.0001 to 10 seconds (10 000 to 0.1 frames per second)",
            )
        })?;
    Ok((frames, frames_line, frame_time))
}

fn parse_frames(
    cur: &mut Cursor<'_>,
    skeleton: &Skeleton,
    frames: usize,
    frames_line: usize,
) -> Result<PoseColumns, BvhError> {
    // Whatever follows the frame time on its line must be blank.
    let rest = cur.rest_of_line();
    if !rest.text.is_empty() {
        return Err(cur.error(rest, "the end of the `Frame Time:` line"));
    }
    let body = &cur.text[cur.pos..];
    let mut motion = MotionReader::new(skeleton, frames, frames_line, cur.file, body.len());
    for (this_line, raw) in (cur.line..).zip(body.split('\n')) {
        // The first piece is the remainder of the `Frame Time:` line (blank, checked above).
        motion.line(this_line, raw.strip_suffix('\r').unwrap_or(raw))?;
    }
    // The end of the text, where missing frames should have been.
    let last_piece = body.rsplit('\n').next().unwrap_or("");
    let eof_line = cur.line + body.bytes().filter(|&b| b == b'\n').count();
    let eof_column = last_piece.trim_end_matches('\r').chars().count() + 1;
    motion.finish(eof_line, eof_column)
}

/// Turns motion lines into poses, one line at a time, with the errors of a frame that has
/// too many or too few values, a value that is not a number, and too many or too few
/// frames.
struct MotionReader<'a> {
    skeleton: &'a Skeleton,
    file: &'a str,
    channels: usize,
    frames: usize,
    frames_line: usize,
    frame: usize,
    row: Vec<f32>,
    local: PoseColumns,
}

impl<'a> MotionReader<'a> {
    /// For `frames` frames of `skeleton` in at most `bytes` bytes of motion text: poses are
    /// allocated for no more frames than those bytes can hold (two bytes a value, "0 "),
    /// so a declared count the text cannot hold allocates nothing for it.
    fn new(
        skeleton: &'a Skeleton,
        frames: usize,
        frames_line: usize,
        file: &'a str,
        bytes: usize,
    ) -> Self {
        let channels = skeleton.channel_count();
        let room = bytes / (2 * channels.max(1)) + 1;
        MotionReader {
            skeleton,
            file,
            channels,
            frames,
            frames_line,
            frame: 0,
            row: Vec::with_capacity(channels),
            local: PoseColumns::identity(skeleton.joint_count(), frames.min(room)),
        }
    }

    /// One line (without its line ending).
    fn line(&mut self, this_line: usize, line: &str) -> Result<(), BvhError> {
        let (channels, frames) = (self.channels, self.frames);
        if line.trim().is_empty() {
            return Ok(());
        }
        if self.frame == frames {
            let col = line.len() - line.trim_start().len() + 1;
            return Err(error_at(
                self.file,
                this_line,
                col,
                format!(
                    "end of motion data after {} (`Frames: {frames}` on line {})",
                    count(frames, "frame"),
                    self.frames_line
                ),
                format!("a line of values for frame {}", frames + 1),
            ));
        }
        self.row.clear();
        for tok in line.split_ascii_whitespace() {
            let column = tok.as_ptr() as usize - line.as_ptr() as usize + 1;
            let n = self.row.len();
            if n == channels {
                return Err(error_at(
                    self.file,
                    this_line,
                    column,
                    format!(
                        "{} in frame {} (one per channel), then the end of the line",
                        count(channels, "value"),
                        self.frame + 1
                    ),
                    format!("an extra value {}", describe(tok)),
                ));
            }
            let v = parse_number(tok).ok_or_else(|| {
                error_at(
                    self.file,
                    this_line,
                    column,
                    format!("a number (value {} of frame {})", n + 1, self.frame + 1),
                    describe(tok),
                )
            })?;
            self.row.push(v);
        }
        if self.row.len() < channels {
            return Err(error_at(
                self.file,
                this_line,
                line.trim_end().len() + 1,
                format!(
                    "{} in frame {} (one per channel)",
                    count(channels, "value"),
                    self.frame + 1
                ),
                format!(
                    "only {} before the end of the line",
                    count(self.row.len(), "value")
                ),
            ));
        }
        // (A frame past the poses allocated cannot complete the declared count: the text
        // is too short for it, and `finish` says so.)
        if self.frame < self.local.frames() {
            set_frame(self.skeleton, &mut self.local, self.frame, &self.row);
        }
        self.frame += 1;
        Ok(())
    }

    /// The poses, once the text ended at `eof_line`, `eof_column`.
    fn finish(self, eof_line: usize, eof_column: usize) -> Result<PoseColumns, BvhError> {
        if self.frame < self.frames {
            return Err(error_at(
                self.file,
                eof_line,
                eof_column,
                format!(
                    "{} (`Frames: {}` on line {})",
                    count(self.frames, "frame"),
                    self.frames,
                    self.frames_line
                ),
                format!(
                    "end of file after {} (truncated motion)",
                    count(self.frame, "frame")
                ),
            ));
        }
        debug_assert_eq!(self.local.frames(), self.frames);
        Ok(self.local)
    }
}
