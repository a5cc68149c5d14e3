//! PCL's point cloud files (`.pcd`, format version 0.7 and the 0.5/0.6 headers before it).
//!
//! A PCD file is a text header (`FIELDS`, `SIZE`, `TYPE`, `COUNT`, `WIDTH`, `HEIGHT`,
//! `VIEWPOINT`, `POINTS`, `DATA`) followed by the points in one of three encodings:
//! - `ascii`: one point per line, fields separated by spaces;
//! - `binary`: the points' records packed one after another, little-endian;
//! - `binary_compressed`: two little-endian `u32` (compressed and uncompressed size), then the
//!   records stored field by field ("structure of arrays") and LZF-compressed.
//!
//! binpick reads `x y z` (required), `normal_x normal_y normal_z`, `rgb`/`rgba` (packed
//! `0x00RRGGBB` in a 4-byte float or unsigned field) and `intensity`; other fields (`_`
//! padding, `curvature`, labels) are skipped. Field types may be any of PCL's
//! (`I`/`U` of 1, 2, 4 or 8 bytes, `F` of 4 or 8).
//!
//! A cloud with `HEIGHT` > 1 is *organised*: point `i` is pixel `(i % WIDTH, i / WIDTH)` of the
//! sensor's image. Points with a non-finite coordinate are holes (no return), not errors: they
//! are left out and the rest keep their pixel, so neighbours in the image stay neighbours.
//!
//! `VIEWPOINT` is the sensor's pose in the cloud's frame (translation, then quaternion
//! `w x y z`). [`read_pcd_cloud`] returns the points in the sensor's frame — what binpick's
//! localisation expects of a scan — by applying the inverse of the viewpoint; the raw file
//! frame is kept in [`PcdCloud::viewpoint`].

use std::io::Write;
use std::path::Path;

use binpick_core::nalgebra::Quaternion;
use binpick_core::{Point3, PointCloud, Pose, Translation3, UnitQuaternion, Vector3};

use crate::error::{read_bytes, IoError, Result};
use crate::write::atomic_write;

/// How a PCD file stores its points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdEncoding {
    /// Text, one point per line.
    Ascii,
    /// Packed little-endian records.
    Binary,
    /// Field-by-field arrays, LZF-compressed.
    BinaryCompressed,
}

impl PcdEncoding {
    /// The word after `DATA` in the header.
    pub fn name(self) -> &'static str {
        match self {
            PcdEncoding::Ascii => "ascii",
            PcdEncoding::Binary => "binary",
            PcdEncoding::BinaryCompressed => "binary_compressed",
        }
    }
}

/// A PCD file's contents.
#[derive(Debug, Clone, PartialEq)]
pub struct PcdCloud {
    /// The points with a finite position, in the file's frame (normals when the file has
    /// them; the pixel of each point when the cloud is organised).
    pub cloud: PointCloud,
    /// Per-point intensity, when the file has an `intensity` field.
    pub intensity: Option<Vec<f32>>,
    /// Per-point colour, when the file has an `rgb` or `rgba` field.
    pub rgb: Option<Vec<[u8; 3]>>,
    /// `WIDTH` and `HEIGHT` of the file (`HEIGHT` 1: unorganised).
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// The sensor's pose in the file's frame (`VIEWPOINT`; identity when absent).
    pub viewpoint: Pose,
    /// How the points were stored.
    pub encoding: PcdEncoding,
    /// Points in the file, holes included.
    pub points_in_file: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    I,
    U,
    F,
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: Kind,
    count: usize,
    /// Byte offset of the field in a packed record.
    offset: usize,
}

struct Header {
    fields: Vec<Field>,
    width: usize,
    height: usize,
    points: usize,
    viewpoint: Pose,
    encoding: PcdEncoding,
    /// Bytes of one packed record.
    record: usize,
    /// Where the data starts in the file.
    data_start: usize,
}

const MAX_POINTS: usize = 200_000_000;

/// The header's lines as read so far, before its `DATA` line closes it.
#[derive(Default)]
struct HeaderLines {
    names: Option<Vec<String>>,
    sizes: Option<Vec<usize>>,
    kinds: Option<Vec<Kind>>,
    counts: Option<Vec<usize>>,
    width: Option<usize>,
    height: Option<usize>,
    points: Option<usize>,
    viewpoint: Option<Pose>,
}

/// A header line's words after its keyword, with the line's number for messages.
struct Words<'a> {
    path: &'a Path,
    line: usize,
    rest: Vec<&'a str>,
}

impl Words<'_> {
    fn error(&self, detail: String) -> IoError {
        IoError::Parse { path: self.path.to_path_buf(), line: self.line, column: None, detail }
    }

    fn numbers(&self, what: &str) -> Result<Vec<usize>> {
        self.rest
            .iter()
            .map(|w| w.parse::<usize>().map_err(|_| self.error(format!("{what}: `{w}` is not a whole number"))))
            .collect()
    }

    fn one(&self, what: &str) -> Result<usize> {
        match self.numbers(what)?.as_slice() {
            [n] => Ok(*n),
            _ => Err(self.error(format!("{what} takes one number, got `{}`", self.rest.join(" ")))),
        }
    }

    fn kinds(&self) -> Result<Vec<Kind>> {
        self.rest
            .iter()
            .map(|w| match *w {
                "I" | "i" => Ok(Kind::I),
                "U" | "u" => Ok(Kind::U),
                "F" | "f" => Ok(Kind::F),
                other => Err(self.error(format!("TYPE `{other}`: must be I, U or F"))),
            })
            .collect()
    }

    fn viewpoint(&self) -> Result<Pose> {
        let v: Vec<f64> = self
            .rest
            .iter()
            .map(|w| w.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<_>>()
            .filter(|v: &Vec<f64>| v.len() == 7)
            .ok_or_else(|| {
                self.error(format!("VIEWPOINT takes 7 numbers (tx ty tz qw qx qy qz), got `{}`", self.rest.join(" ")))
            })?;
        let q = Quaternion::new(v[3], v[4], v[5], v[6]);
        if q.norm() < 1e-9 {
            return Err(self.error("VIEWPOINT: the quaternion is zero".into()));
        }
        Ok(Pose::from_parts(Translation3::new(v[0], v[1], v[2]), UnitQuaternion::from_quaternion(q)))
    }

    fn encoding(&self) -> Result<PcdEncoding> {
        match self.rest.first().map(|s| s.to_ascii_lowercase()).as_deref() {
            Some("ascii") => Ok(PcdEncoding::Ascii),
            Some("binary") => Ok(PcdEncoding::Binary),
            Some("binary_compressed") => Ok(PcdEncoding::BinaryCompressed),
            other => {
                Err(self.error(format!("DATA `{}`: must be ascii, binary or binary_compressed", other.unwrap_or(""))))
            }
        }
    }
}

impl HeaderLines {
    /// Takes one line before `DATA`.
    fn take(&mut self, key: &str, w: &Words) -> Result<()> {
        match key {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => self.names = Some(w.rest.iter().map(|s| s.to_string()).collect()),
            "SIZE" => self.sizes = Some(w.numbers("SIZE")?),
            "TYPE" => self.kinds = Some(w.kinds()?),
            "COUNT" => self.counts = Some(w.numbers("COUNT")?),
            "WIDTH" => self.width = Some(w.one("WIDTH")?),
            "HEIGHT" => self.height = Some(w.one("HEIGHT")?),
            "POINTS" => self.points = Some(w.one("POINTS")?),
            "VIEWPOINT" => self.viewpoint = Some(w.viewpoint()?),
            other => return Err(w.error(format!("`{other}` is not a PCD header keyword"))),
        }
        Ok(())
    }

    /// The fields' layout in a packed record, and the record's size.
    fn fields(&self, path: &Path) -> Result<(Vec<Field>, usize)> {
        let names = self.names.as_ref().ok_or_else(|| IoError::format(path, "the PCD header has no FIELDS line"))?;
        let n = names.len();
        let sizes = self.sizes.clone().unwrap_or_else(|| vec![4; n]);
        let kinds = self.kinds.clone().unwrap_or_else(|| vec![Kind::F; n]);
        let counts = self.counts.clone().unwrap_or_else(|| vec![1; n]);
        if sizes.len() != n || kinds.len() != n || counts.len() != n {
            return Err(IoError::format(
                path,
                format!(
                    "the header's FIELDS ({n}), SIZE ({}), TYPE ({}) and COUNT ({}) disagree in length",
                    sizes.len(),
                    kinds.len(),
                    counts.len()
                ),
            ));
        }
        let mut fields = Vec::with_capacity(n);
        let mut offset = 0usize;
        for i in 0..n {
            let ok = match kinds[i] {
                Kind::F => matches!(sizes[i], 4 | 8),
                _ => matches!(sizes[i], 1 | 2 | 4 | 8),
            };
            if !ok || counts[i] == 0 || counts[i] > 4096 {
                return Err(IoError::field(
                    path,
                    format!("field {}", names[i]),
                    format!("SIZE {} TYPE {:?} COUNT {}", sizes[i], kinds[i], counts[i]),
                    "not a PCD field type (F takes 4 or 8 bytes, I and U 1, 2, 4 or 8; COUNT 1..4096)",
                ));
            }
            fields.push(Field { name: names[i].clone(), size: sizes[i], kind: kinds[i], count: counts[i], offset });
            offset += sizes[i] * counts[i];
        }
        for axis in ["x", "y", "z"] {
            if !fields.iter().any(|f| f.name == axis) {
                return Err(IoError::format(
                    path,
                    format!("the cloud has no `{axis}` field (FIELDS {})", names.join(" ")),
                ));
            }
        }
        Ok((fields, offset))
    }

    /// The header, closed by its `DATA` line; the data start at byte `data_start`.
    fn finish(self, path: &Path, encoding: PcdEncoding, data_start: usize) -> Result<Header> {
        let (fields, record) = self.fields(path)?;
        let width = self.width.ok_or_else(|| IoError::format(path, "the PCD header has no WIDTH line"))?;
        let height = self.height.unwrap_or(1);
        let points = self.points.unwrap_or(width.saturating_mul(height));
        if points > MAX_POINTS {
            return Err(IoError::field(path, "POINTS", points, format!("more than {MAX_POINTS} points")));
        }
        if width.checked_mul(height) != Some(points) {
            return Err(IoError::format(path, format!("WIDTH {width} x HEIGHT {height} is not POINTS {points}")));
        }
        let viewpoint = self.viewpoint.unwrap_or_else(Pose::identity);
        Ok(Header { fields, width, height, points, viewpoint, encoding, record, data_start })
    }
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header> {
    let mut pos = 0;
    let mut line_no = 0;
    let mut lines = HeaderLines::default();
    loop {
        if pos >= bytes.len() {
            return Err(IoError::format(
                path,
                "the PCD header ends before its DATA line (truncated, or not a PCD file)",
            ));
        }
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| pos + e);
        line_no += 1;
        let line = std::str::from_utf8(&bytes[pos..end])
            .map_err(|_| IoError::Parse {
                path: path.to_path_buf(),
                line: line_no,
                column: None,
                detail: "the header is not text (not a PCD file?)".into(),
            })?
            .trim();
        pos = (end + 1).min(bytes.len());
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut words = line.split_whitespace();
        let key = words.next().unwrap_or("").to_ascii_uppercase();
        let w = Words { path, line: line_no, rest: words.collect() };
        if key == "DATA" {
            return lines.finish(path, w.encoding()?, pos);
        }
        lines.take(&key, &w)?;
    }
}

fn lzf_decompress(input: &[u8], out_len: usize) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(out_len);
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let run = ctrl + 1;
            let lit = input.get(ip..ip + run)?;
            if out.len() + run > out_len {
                return None;
            }
            out.extend_from_slice(lit);
            ip += run;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input.get(ip)? as usize;
                ip += 1;
            }
            let back = ((ctrl & 0x1f) << 8) + *input.get(ip)? as usize + 1;
            ip += 1;
            len += 2;
            if back > out.len() || out.len() + len > out_len {
                return None;
            }
            let start = out.len() - back;
            if back >= len {
                out.extend_from_within(start..start + len);
            } else {
                // An overlapping copy repeats the last `back` bytes.
                for k in 0..len {
                    let b = out[start + k];
                    out.push(b);
                }
            }
        }
    }
    (out.len() == out_len).then_some(out)
}

/// Compresses bytes into an LZF stream that [`lzf_decompress`] (and liblzf) reads back.
fn lzf_compress(input: &[u8]) -> Vec<u8> {
    const HASH_BITS: u32 = 14;
    const MAX_OFF: usize = 1 << 13;
    const MAX_REF: usize = (1 << 8) + (1 << 3);
    let mut table = vec![usize::MAX; 1 << HASH_BITS];
    let mut out = Vec::with_capacity(input.len() / 2 + 16);
    let mut lit_start = 0;
    let flush = |out: &mut Vec<u8>, lits: &[u8]| {
        for chunk in lits.chunks(32) {
            out.push((chunk.len() - 1) as u8);
            out.extend_from_slice(chunk);
        }
    };
    let mut ip = 0;
    while ip + 2 < input.len() {
        let h = ((u32::from(input[ip]) << 16 | u32::from(input[ip + 1]) << 8 | u32::from(input[ip + 2]))
            .wrapping_mul(2654435761)
            >> (32 - HASH_BITS)) as usize;
        let cand = table[h];
        table[h] = ip;
        if cand != usize::MAX && ip - cand <= MAX_OFF && input[cand..cand + 3] == input[ip..ip + 3] {
            let max = (input.len() - ip).min(MAX_REF);
            let mut len = 3;
            while len < max && input[cand + len] == input[ip + len] {
                len += 1;
            }
            flush(&mut out, &input[lit_start..ip]);
            let off = ip - cand - 1;
            let l = len - 2;
            if l < 7 {
                out.push(((l << 5) | (off >> 8)) as u8);
            } else {
                out.push(((7 << 5) | (off >> 8)) as u8);
                out.push((l - 7) as u8);
            }
            out.push((off & 0xff) as u8);
            ip += len;
            lit_start = ip;
        } else {
            ip += 1;
        }
    }
    flush(&mut out, &input[lit_start..]);
    out
}

/// Where a field's first value is, the step between points, its reader, and whether it is a
/// 4-byte float.
type FieldReader = (usize, usize, fn(&[u8]) -> f64, bool);

/// The reader of one field type, chosen once per field rather than per value.
fn decoder(kind: Kind, size: usize) -> fn(&[u8]) -> f64 {
    fn arr<const N: usize>(b: &[u8]) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&b[..N]);
        a
    }
    match (kind, size) {
        (Kind::F, 4) => |b| f32::from_le_bytes(arr(b)) as f64,
        (Kind::F, _) => |b| f64::from_le_bytes(arr(b)),
        (Kind::U, 1) => |b| b[0] as f64,
        (Kind::U, 2) => |b| u16::from_le_bytes(arr(b)) as f64,
        (Kind::U, 4) => |b| u32::from_le_bytes(arr(b)) as f64,
        (Kind::U, _) => |b| u64::from_le_bytes(arr(b)) as f64,
        (Kind::I, 1) => |b| b[0] as i8 as f64,
        (Kind::I, 2) => |b| i16::from_le_bytes(arr(b)) as f64,
        (Kind::I, 4) => |b| i32::from_le_bytes(arr(b)) as f64,
        (Kind::I, _) => |b| i64::from_le_bytes(arr(b)) as f64,
    }
}

/// The packed colour of an `rgb` field's first 4 bytes (`0x00RRGGBB`, little-endian).
fn colour(b: &[u8]) -> [u8; 3] {
    [b[2], b[1], b[0]]
}

/// The points of a cloud, its finite ones only, with what goes with them.
struct Assembled {
    points: Vec<Point3>,
    normals: Vec<Vector3>,
    index: Vec<u32>,
    intensity: Vec<f32>,
    rgb: Vec<[u8; 3]>,
}

/// One pass over the points (slots: x, y, z, then normal_x..z when `has_normal`, then
/// intensity), leaving out those without a finite position.
fn assemble(
    n: usize,
    organised: bool,
    has_normal: bool,
    has_int: bool,
    has_rgb: bool,
    get: impl Fn(usize, usize) -> f64,
    col: impl Fn(usize) -> [u8; 3],
) -> Assembled {
    let int_slot = if has_normal { 6 } else { 3 };
    let mut a = Assembled {
        points: Vec::with_capacity(n),
        normals: Vec::with_capacity(if has_normal { n } else { 0 }),
        index: Vec::with_capacity(if organised { n } else { 0 }),
        intensity: Vec::with_capacity(if has_int { n } else { 0 }),
        rgb: Vec::with_capacity(if has_rgb { n } else { 0 }),
    };
    for i in 0..n {
        let p = Point3::new(get(0, i), get(1, i), get(2, i));
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            continue;
        }
        a.points.push(p);
        if has_normal {
            let v = Vector3::new(get(3, i), get(4, i), get(5, i));
            // A point PCL could not estimate a normal for has NaN or zero: give it the ray's.
            let len = v.norm();
            let ok = len.is_finite() && len > 1e-9;
            a.normals.push(if ok { v / len } else { -(p.coords.try_normalize(1e-12).unwrap_or(Vector3::z())) });
        }
        if organised {
            a.index.push(i as u32);
        }
        if has_int {
            a.intensity.push(get(int_slot, i) as f32);
        }
        if has_rgb {
            a.rgb.push(col(i));
        }
    }
    a
}

/// Reads a PCD file.
///
/// # Errors
/// [`IoError::Io`] for an unreadable file; [`IoError::Parse`] / [`IoError::Format`] /
/// [`IoError::Field`] for a header that is not PCD, sizes that disagree, a truncated or corrupt
/// payload, or a cloud without `x y z`; never a panic.
pub fn read_pcd(path: &Path) -> Result<PcdCloud> {
    let bytes = read_bytes(path)?;
    let h = parse_header(path, &bytes)?;
    let data = &bytes[h.data_start.min(bytes.len())..];
    let n = h.points;
    let wanted = Wanted::of(path, &h)?;
    // Every point takes at least one byte of payload (LZF packs at most ~90 bytes into one):
    // a header that claims more points than that cannot allocate for them.
    if n > data.len().saturating_mul(96).max(64) {
        return Err(IoError::format(path, format!("the payload ({} bytes) is too short for POINTS {n}", data.len())));
    }
    let Assembled { points, normals, index, intensity, rgb } = match h.encoding {
        PcdEncoding::Ascii => {
            let header_lines = bytes[..h.data_start.min(bytes.len())].iter().filter(|&&b| b == b'\n').count();
            read_ascii(path, data, header_lines, &h, &wanted)?
        }
        PcdEncoding::Binary => {
            let need = h.record * n;
            if data.len() < need {
                return Err(truncated(path, data.len() / h.record.max(1), n));
            }
            read_packed(&data[..need], true, &h, &wanted)
        }
        PcdEncoding::BinaryCompressed => read_packed(&unpack(path, data, &h)?, false, &h, &wanted),
    };
    let organised = h.height > 1;
    let mut cloud = PointCloud::new(points);
    if wanted.normal.is_some() {
        cloud = cloud.with_normals(normals).map_err(|e| IoError::format(path, e.to_string()))?;
    }
    if organised {
        let (w, hh) = (u32::try_from(h.width), u32::try_from(h.height));
        let (Ok(w), Ok(hh)) = (w, hh) else {
            return Err(IoError::format(path, "an organised cloud too large for an image"));
        };
        cloud = cloud.with_pixels(w, hh, index).map_err(|e| IoError::format(path, e.to_string()))?;
    }
    Ok(PcdCloud {
        cloud,
        intensity: wanted.intensity.map(|_| intensity),
        rgb: wanted.rgb.map(|_| rgb),
        width: h.width as u32,
        height: h.height as u32,
        viewpoint: h.viewpoint,
        encoding: h.encoding,
        points_in_file: n,
    })
}

/// The fields binpick reads, by their index in the header.
struct Wanted {
    /// x, y, z, then the normal's three when present, then intensity when present: the
    /// slots [`assemble`] reads.
    slots: Vec<usize>,
    normal: Option<[usize; 3]>,
    intensity: Option<usize>,
    rgb: Option<usize>,
}

impl Wanted {
    fn of(path: &Path, h: &Header) -> Result<Wanted> {
        let find = |name: &str| h.fields.iter().position(|f| f.name == name);
        let normal = match (find("normal_x"), find("normal_y"), find("normal_z")) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        let intensity = find("intensity");
        let rgb = find("rgb").or_else(|| find("rgba"));
        if let Some(k) = rgb {
            if h.fields[k].size != 4 {
                return Err(IoError::field(
                    path,
                    h.fields[k].name.clone(),
                    h.fields[k].size,
                    "a packed colour takes 4 bytes",
                ));
            }
        }
        let slots = [find("x"), find("y"), find("z")]
            .into_iter()
            .flatten()
            .chain(normal.into_iter().flatten())
            .chain(intensity)
            .collect();
        Ok(Wanted { slots, normal, intensity, rgb })
    }

    fn assemble(
        &self,
        n: usize,
        h: &Header,
        get: impl Fn(usize, usize) -> f64,
        col: impl Fn(usize) -> [u8; 3],
    ) -> Assembled {
        assemble(n, h.height > 1, self.normal.is_some(), self.intensity.is_some(), self.rgb.is_some(), get, col)
    }
}

fn truncated(path: &Path, got: usize, n: usize) -> IoError {
    IoError::format(path, format!("the payload is truncated: {got} of {n} points present"))
}

/// An `ascii` payload: one point per line (the header took `header_lines` lines).
fn read_ascii(path: &Path, data: &[u8], header_lines: usize, h: &Header, wanted: &Wanted) -> Result<Assembled> {
    let n = h.points;
    let text = std::str::from_utf8(data).map_err(|_| IoError::format(path, "an ascii PCD payload that is not text"))?;
    let words_per_point: usize = h.fields.iter().map(|f| f.count).sum();
    // The word of each field's first element on a line.
    let mut word_of = Vec::with_capacity(h.fields.len());
    let mut w = 0;
    for f in &h.fields {
        word_of.push(w);
        w += f.count;
    }
    // values[w][i]: wanted field w of point i.
    let mut values: Vec<Vec<f64>> = vec![Vec::with_capacity(n); wanted.slots.len()];
    let mut colours: Vec<[u8; 3]> = Vec::new();
    let mut got = 0;
    for (li, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let error = |detail: String| IoError::Parse {
            path: path.to_path_buf(),
            line: header_lines + li + 1,
            column: None,
            detail,
        };
        if got == n {
            return Err(error(format!("more points than POINTS {n}")));
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.len() != words_per_point {
            return Err(error(format!("{} values where the fields give {words_per_point}", words.len())));
        }
        let parse = |k: usize| -> Result<f64> {
            let s = words[word_of[k]];
            let v = if s.eq_ignore_ascii_case("nan") { Some(f64::NAN) } else { s.parse::<f64>().ok() };
            v.ok_or_else(|| error(format!("field `{}`: `{s}` is not a number", h.fields[k].name)))
        };
        for (slot, &k) in wanted.slots.iter().enumerate() {
            values[slot].push(parse(k)?);
        }
        if let Some(k) = wanted.rgb {
            let v = parse(k)?;
            // PCL writes a float-typed rgb as the float whose bits are the colour.
            let bits = match h.fields[k].kind {
                Kind::F => (v as f32).to_bits(),
                _ => v as u32,
            };
            colours.push(colour(&bits.to_le_bytes()));
        }
        got += 1;
    }
    if got < n {
        return Err(truncated(path, got, n));
    }
    Ok(wanted.assemble(n, h, |slot, i| values[slot][i], |i| colours[i]))
}

/// A `binary_compressed` payload unpacked to its field-by-field arrays.
fn unpack(path: &Path, data: &[u8], h: &Header) -> Result<Vec<u8>> {
    let n = h.points;
    let word = |i: usize| data.get(i..i + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    let (Some(packed), Some(unpacked)) = (word(0), word(4)) else {
        return Err(IoError::format(path, "the compressed payload is truncated before its sizes"));
    };
    if unpacked != h.record * n || unpacked > packed.saturating_mul(96).max(64) {
        return Err(IoError::format(
            path,
            format!(
                "the compressed payload unpacks to {unpacked} bytes, but {n} points of {} bytes need {}",
                h.record,
                h.record * n
            ),
        ));
    }
    let body = data.get(8..8 + packed).ok_or_else(|| {
        IoError::format(
            path,
            format!("the compressed payload is truncated: {} of {packed} bytes", data.len().saturating_sub(8)),
        )
    })?;
    if unpacked == 0 {
        return Ok(Vec::new());
    }
    lzf_decompress(body, unpacked).ok_or_else(|| IoError::format(path, "the compressed payload is corrupt (LZF)"))
}

/// Packed records (`interleaved`: point by point, as `binary` stores them; else field by
/// field, as `binary_compressed` does once unpacked), long enough for every point.
fn read_packed(buf: &[u8], interleaved: bool, h: &Header, wanted: &Wanted) -> Assembled {
    let n = h.points;
    // Byte position of element 0 of field k of point 0, and the step between points.
    let first = |k: usize| -> usize {
        let f = &h.fields[k];
        if interleaved {
            f.offset
        } else {
            f.offset * n
        }
    };
    let stride = |k: usize| if interleaved { h.record } else { h.fields[k].size * h.fields[k].count };
    // Per wanted field: where point 0's value is, the step between points, its reader.
    let meta: Vec<FieldReader> = wanted
        .slots
        .iter()
        .map(|&k| {
            let f = &h.fields[k];
            (first(k), stride(k), decoder(f.kind, f.size), (f.kind, f.size) == (Kind::F, 4))
        })
        .collect();
    let get = |slot: usize, i: usize| {
        let (first, stride, decode, f4) = meta[slot];
        let b = &buf[first + i * stride..];
        if f4 {
            // The common case, inlined: PCL writes 4-byte floats.
            f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64
        } else {
            decode(b)
        }
    };
    let rgb = wanted.rgb.map(|k| (first(k), stride(k)));
    let col = |i: usize| rgb.map_or([0; 3], |(first, stride)| colour(&buf[first + i * stride..]));
    wanted.assemble(n, h, get, col)
}

/// Reads a PCD file as a scan: its finite points (and normals) in the sensor's frame, i.e.
/// with the inverse of `VIEWPOINT` applied (a no-op for the usual identity viewpoint).
///
/// # Errors
/// As [`read_pcd`], and [`IoError::Format`] for a cloud without a single finite point.
pub fn read_pcd_cloud(path: &Path) -> Result<PointCloud> {
    let c = read_pcd(path)?;
    if c.cloud.is_empty() {
        return Err(IoError::format(
            path,
            format!("the cloud has no finite point ({} points in the file, all NaN)", c.points_in_file),
        ));
    }
    if c.viewpoint == Pose::identity() {
        return Ok(c.cloud);
    }
    let inv = c.viewpoint.inverse();
    let (points, normals, grid) = c.cloud.into_parts();
    let mut cloud = PointCloud::new(points.iter().map(|p| inv * p).collect());
    if let Some(n) = normals {
        cloud = cloud
            .with_normals(n.iter().map(|v| inv.rotation * v).collect())
            .map_err(|e| IoError::format(path, e.to_string()))?;
    }
    if let Some(g) = grid {
        cloud = cloud.with_pixels(g.width, g.height, g.index).map_err(|e| IoError::format(path, e.to_string()))?;
    }
    Ok(cloud)
}

/// Writes a cloud as PCD (`x y z`, `normal_x normal_y normal_z` when it has normals, as 4-byte
/// floats). An organised cloud (one with pixels) is written as its full `width` x `height`
/// image, with NaN where no point is; otherwise `HEIGHT` is 1.
///
/// # Errors
/// [`IoError::Io`]; the file is written atomically.
pub fn write_pcd(path: &Path, cloud: &PointCloud, encoding: PcdEncoding) -> Result<()> {
    let with_normals = cloud.normals().is_some();
    let fields: &[&str] =
        if with_normals { &["x", "y", "z", "normal_x", "normal_y", "normal_z"] } else { &["x", "y", "z"] };
    let nf = fields.len();
    let (width, height, slots): (usize, usize, Vec<Option<usize>>) = match cloud.grid() {
        Some(g) => {
            let mut slots = vec![None; g.width as usize * g.height as usize];
            for (i, &idx) in g.index.iter().enumerate() {
                slots[idx as usize] = Some(i);
            }
            (g.width as usize, g.height as usize, slots)
        }
        None => (cloud.len(), 1, (0..cloud.len()).map(Some).collect()),
    };
    let row = |slot: &Option<usize>| -> [f32; 6] {
        match slot {
            None => [f32::NAN; 6],
            Some(i) => {
                let p = cloud.points()[*i];
                let n = cloud.normals().map_or(Vector3::zeros(), |n| n[*i]);
                [p.x as f32, p.y as f32, p.z as f32, n.x as f32, n.y as f32, n.z as f32]
            }
        }
    };
    let mut header = String::from("# .PCD v0.7 - Point Cloud Data file format (written by binpick)\nVERSION 0.7\n");
    header.push_str(&format!("FIELDS {}\n", fields.join(" ")));
    header.push_str(&format!("SIZE {}\n", vec!["4"; nf].join(" ")));
    header.push_str(&format!("TYPE {}\n", vec!["F"; nf].join(" ")));
    header.push_str(&format!("COUNT {}\n", vec!["1"; nf].join(" ")));
    header.push_str(&format!(
        "WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {}\nDATA {}\n",
        width * height,
        encoding.name()
    ));
    atomic_write(path, |w| {
        let io = |e| IoError::io(path, e);
        w.write_all(header.as_bytes()).map_err(io)?;
        match encoding {
            PcdEncoding::Ascii => {
                for s in &slots {
                    let r = row(s);
                    let line: Vec<String> =
                        r[..nf].iter().map(|v| if v.is_nan() { "nan".into() } else { format!("{v}") }).collect();
                    writeln!(w, "{}", line.join(" ")).map_err(io)?;
                }
            }
            PcdEncoding::Binary => {
                let mut buf = Vec::with_capacity(slots.len() * nf * 4);
                for s in &slots {
                    for v in &row(s)[..nf] {
                        buf.extend_from_slice(&v.to_le_bytes());
                    }
                }
                w.write_all(&buf).map_err(io)?;
            }
            PcdEncoding::BinaryCompressed => {
                let rows: Vec<[f32; 6]> = slots.iter().map(row).collect();
                let mut soa = Vec::with_capacity(rows.len() * nf * 4);
                for k in 0..nf {
                    for r in &rows {
                        soa.extend_from_slice(&r[k].to_le_bytes());
                    }
                }
                let packed = lzf_compress(&soa);
                w.write_all(&(packed.len() as u32).to_le_bytes()).map_err(io)?;
                w.write_all(&(soa.len() as u32).to_le_bytes()).map_err(io)?;
                w.write_all(&packed).map_err(io)?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lzf_round_trips_runs_repeats_and_noise() {
        let mut data: Vec<u8> = (0..5000u32).map(|i| (i % 7) as u8).collect();
        data.extend((0..3000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8));
        data.extend(std::iter::repeat_n(9u8, 1000));
        let packed = lzf_compress(&data);
        assert!(packed.len() < data.len());
        assert_eq!(lzf_decompress(&packed, data.len()).as_deref(), Some(&data[..]));
        assert_eq!(lzf_decompress(&lzf_compress(&[]), 0).as_deref(), Some(&[][..]));
        assert_eq!(lzf_decompress(&lzf_compress(&[1, 2]), 2).as_deref(), Some(&[1u8, 2][..]));
    }

    #[test]
    fn lzf_reads_a_hand_made_back_reference() {
        // Literal "ab", then a reference of length 4 one... two bytes back: "ababab".
        let stream = [1, b'a', b'b', (2 << 5), 1];
        assert_eq!(lzf_decompress(&stream, 6).as_deref(), Some(&b"ababab"[..]));
        // A reference before the start is corrupt, not a panic.
        assert_eq!(lzf_decompress(&[(2 << 5), 5], 4), None);
    }
}
