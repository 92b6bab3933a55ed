//! The one SVG writer: every SVG file regionink writes starts with the same header, formats its
//! numbers the same way ([`number`]: fixed decimals, trailing zeros and `-0` dropped), escapes
//! every attribute value and text ([`escape`]) and names its elements with [`id`].
//!
//! A document is written in order: [`Svg::new`] writes the XML declaration and the `<svg>` root
//! (width, height, a matching viewBox, and any extra root attributes); [`Svg::element`] starts an
//! element whose attributes are added one by one, then ends it empty, with text, or open (closed
//! later by [`Svg::close`]); [`Svg::finish`] closes what is still open and the root. One element
//! a line. [`PathData`] builds a path's `d` with the same numbers (`M1 2L3 4Z`).
//!
//! Inkscape layers: a document whose root declares [`INKSCAPE_ROOT`] may open groups with
//! [`Svg::layer`] (`<g inkscape:groupmode="layer" inkscape:label="fills" id="layer-fills">`),
//! which Inkscape's Layers panel lists; other viewers see plain groups.

use std::borrow::Cow;
use std::fmt::{Display, Write as _};

/// Decimals of coordinates unless a document asks for others (1/1000 px).
pub const DECIMALS: usize = 3;

/// `v` with at most `decimals` decimals, no trailing zeros, and `0` for `-0`.
pub fn number(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { &s };
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// `text` with `&`, `<`, `>`, `"` and `'` as XML entities (borrowed when there are none).
pub fn escape(text: &str) -> Cow<'_, str> {
    if !text.contains(['&', '<', '>', '"', '\'']) {
        return Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    Cow::Owned(out)
}

/// An element id: `prefix` and `parts` joined by `-` (`id("line", [3])` is `line-3`).
pub fn id<T: Display>(prefix: &str, parts: impl IntoIterator<Item = T>) -> String {
    let mut out = prefix.to_string();
    for part in parts {
        let _ = write!(out, "-{part}");
    }
    out
}

/// An sRGB colour as `#rrggbb`.
pub fn hex([r, g, b]: [u8; 3]) -> String {
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// The Inkscape namespace (of `inkscape:groupmode` and `inkscape:label`).
pub const INKSCAPE_NS: &str = "http://www.inkscape.org/namespaces/inkscape";

/// The root attribute that declares [`INKSCAPE_NS`], for [`Svg::with_root`]; [`Svg::layer`]
/// needs it.
pub const INKSCAPE_ROOT: (&str, &str) = ("xmlns:inkscape", INKSCAPE_NS);

/// An SVG document being written.
pub struct Svg {
    out: String,
    decimals: usize,
    open: Vec<&'static str>,
    inkscape: bool,
}

impl Svg {
    /// A document of `width` x `height` pixels (viewBox `0 0 width height`), numbers to
    /// [`DECIMALS`] decimals.
    pub fn new(width: u32, height: u32) -> Self {
        Self::with_root(width, height, &[], DECIMALS)
    }

    /// As [`Svg::new`], with extra attributes on the root and numbers to `decimals` decimals.
    pub fn with_root(width: u32, height: u32, root: &[(&str, &str)], decimals: usize) -> Self {
        let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}""#
        );
        for (name, value) in root {
            let _ = write!(out, r#" {name}="{}""#, escape(value));
        }
        out.push_str(">\n");
        let inkscape = root.contains(&INKSCAPE_ROOT);
        Self { out, decimals, open: Vec::new(), inkscape }
    }

    /// `v` formatted as this document's numbers.
    pub fn num(&self, v: f64) -> String {
        number(v, self.decimals)
    }

    /// An empty path data with this document's numbers.
    pub fn path(&self) -> PathData {
        PathData { d: String::new(), decimals: self.decimals }
    }

    /// Starts a `tag` element; add attributes, then end it.
    pub fn element(&mut self, tag: &'static str) -> Element<'_> {
        self.out.push('<');
        self.out.push_str(tag);
        Element { svg: self, tag }
    }

    /// Starts an Inkscape layer, a group with `inkscape:groupmode="layer"`, `inkscape:label`
    /// `label` and `id` `layer-label`; add attributes, then [`Element::open`] it.
    ///
    /// # Panics
    /// When the root does not declare [`INKSCAPE_ROOT`] (the document would not be XML).
    pub fn layer(&mut self, label: &str) -> Element<'_> {
        assert!(self.inkscape, "an Inkscape layer in a document whose root does not declare xmlns:inkscape");
        self.element("g")
            .attr("inkscape:groupmode", "layer")
            .attr("inkscape:label", label)
            .attr("id", id("layer", [label]))
    }

    /// Closes the innermost open element.
    pub fn close(&mut self) {
        if let Some(tag) = self.open.pop() {
            let _ = writeln!(self.out, "</{tag}>");
        }
    }

    /// The document, every open element and the root closed.
    pub fn finish(mut self) -> String {
        while !self.open.is_empty() {
            self.close();
        }
        self.out.push_str("</svg>\n");
        self.out
    }
}

/// An element whose start tag is being written.
pub struct Element<'a> {
    svg: &'a mut Svg,
    tag: &'static str,
}

impl Element<'_> {
    /// Adds `name="value"`, the value escaped.
    pub fn attr(self, name: &str, value: impl Display) -> Self {
        let value = value.to_string();
        let _ = write!(self.svg.out, r#" {name}="{}""#, escape(&value));
        self
    }

    /// Adds `name="value"` when `value` is `Some`.
    pub fn attr_opt(self, name: &str, value: Option<impl Display>) -> Self {
        match value {
            Some(v) => self.attr(name, v),
            None => self,
        }
    }

    /// Adds a number attribute, formatted as the document's numbers.
    pub fn num(self, name: &str, v: f64) -> Self {
        let v = self.svg.num(v);
        self.attr(name, v)
    }

    /// Adds a number attribute with `decimals` decimals instead of the document's.
    pub fn num_with(self, name: &str, v: f64, decimals: usize) -> Self {
        self.attr(name, number(v, decimals))
    }

    /// Ends the element empty: `<tag .../>`.
    pub fn end(self) {
        self.svg.out.push_str("/>\n");
    }

    /// Ends the element with escaped `text` as its content.
    pub fn text(self, text: &str) {
        let _ = writeln!(self.svg.out, ">{}</{}>", escape(text), self.tag);
    }

    /// Leaves the element open for children, until [`Svg::close`].
    pub fn open(self) {
        self.svg.out.push_str(">\n");
        self.svg.open.push(self.tag);
    }
}

/// A path's `d`: `M x y`, `L x y` and `Z` with no spaces between commands (`M1 2L3 4Z`).
#[derive(Clone, Debug)]
pub struct PathData {
    d: String,
    decimals: usize,
}

impl PathData {
    /// Starts a subpath at (x, y).
    pub fn move_to(&mut self, x: f64, y: f64) {
        let _ = write!(self.d, "M{} {}", number(x, self.decimals), number(y, self.decimals));
    }

    /// A line to (x, y).
    pub fn line_to(&mut self, x: f64, y: f64) {
        let _ = write!(self.d, "L{} {}", number(x, self.decimals), number(y, self.decimals));
    }

    /// Closes the subpath.
    pub fn close(&mut self) {
        self.d.push('Z');
    }

    /// A polygon or polyline through `points`: `M` then `L`s, `Z` when `closed`; nothing when
    /// `points` is empty.
    pub fn poly(&mut self, points: impl IntoIterator<Item = (f64, f64)>, closed: bool) {
        let mut any = false;
        for (k, (x, y)) in points.into_iter().enumerate() {
            if k == 0 {
                self.move_to(x, y)
            } else {
                self.line_to(x, y)
            }
            any = true;
        }
        if any && closed {
            self.close();
        }
    }

    /// Whether nothing has been added.
    pub fn is_empty(&self) -> bool {
        self.d.is_empty()
    }

    /// The `d` text.
    pub fn as_str(&self) -> &str {
        &self.d
    }
}

impl Display for PathData {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.d)
    }
}

/// `points` as an SVG `points` list, `x,y` pairs separated by spaces, numbers to `decimals`.
pub fn points(points: impl IntoIterator<Item = (f64, f64)>, decimals: usize) -> String {
    let mut out = String::new();
    for (i, (x, y)) in points.into_iter().enumerate() {
        let sep = if i == 0 { "" } else { " " };
        let _ = write!(out, "{sep}{},{}", number(x, decimals), number(y, decimals));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_drop_trailing_zeros_and_negative_zero() {
        assert_eq!(number(5.0, 3), "5");
        assert_eq!(number(10.5, 3), "10.5");
        assert_eq!(number(-0.0001, 3), "0");
        assert_eq!(number(1.23456, 2), "1.23");
        assert_eq!(number(120.0, 0), "120");
    }

    #[test]
    fn a_document_is_escaped_nested_and_closed() {
        let mut svg = Svg::with_root(40, 20, &[("font-size", "9")], 2);
        svg.element("rect").attr("width", 40).attr("fill", "white").end();
        svg.element("g").attr("id", id("curves", [1, 2])).open();
        let mut d = svg.path();
        d.poly([(5.0, 10.5), (35.0, 10.5)], true);
        svg.element("path").attr("d", &d).attr_opt("fill-opacity", None::<f64>).end();
        svg.element("text").num("x", 1.005).text("a < b & \"c\"");
        let doc = svg.finish();
        assert_eq!(
            doc,
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
             <svg xmlns=\"http://www.w3.org/2000/svg\" width=\"40\" height=\"20\" viewBox=\"0 0 40 20\" font-size=\"9\">\n\
             <rect width=\"40\" fill=\"white\"/>\n\
             <g id=\"curves-1-2\">\n\
             <path d=\"M5 10.5L35 10.5Z\"/>\n\
             <text x=\"1\">a &lt; b &amp; &quot;c&quot;</text>\n\
             </g>\n\
             </svg>\n"
        );
        assert_eq!(points([(1.0, 2.26), (3.0, 4.0)], 1), "1,2.3 3,4");
    }

    #[test]
    fn layers_are_inkscape_groups_in_a_document_that_declares_the_namespace() {
        let mut svg = Svg::with_root(10, 10, &[INKSCAPE_ROOT], 2);
        svg.layer("fills").attr("stroke", "none").open();
        svg.element("rect").attr("width", 10).end();
        let doc = svg.finish();
        assert_eq!(
            doc,
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
             <svg xmlns=\"http://www.w3.org/2000/svg\" width=\"10\" height=\"10\" viewBox=\"0 0 10 10\" \
             xmlns:inkscape=\"http://www.inkscape.org/namespaces/inkscape\">\n\
             <g inkscape:groupmode=\"layer\" inkscape:label=\"fills\" id=\"layer-fills\" stroke=\"none\">\n\
             <rect width=\"10\"/>\n\
             </g>\n\
             </svg>\n"
        );
    }

    #[test]
    #[should_panic(expected = "xmlns:inkscape")]
    fn a_layer_needs_the_namespace_on_the_root() {
        Svg::new(10, 10).layer("paper").open();
    }
}
