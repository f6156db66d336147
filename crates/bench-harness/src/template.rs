//! The fill-in templates of the pages the harness writes (`src/assets/*.html`, `*.md`).

/// `template` with every `{{key}}` replaced by its value, in one pass (a value's own text is
/// never scanned for keys). A key without a value is left as it is.
///
/// ```
/// let t = bench_harness::template::fill("a {{x}} b {{y}} {{z}}", &[("x", "1"), ("y", "{{x}}")]);
/// assert_eq!(t, "a 1 b {{x}} {{z}}");
/// ```
pub fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(template.len() + values.iter().map(|(_, v)| v.len()).sum::<usize>());
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        match after.find("}}") {
            Some(end) => {
                let key = &after[..end];
                match values.iter().find(|(k, _)| *k == key) {
                    Some((_, v)) => out.push_str(v),
                    None => {
                        out.push_str("{{");
                        out.push_str(key);
                        out.push_str("}}");
                    }
                }
                rest = &after[end + 2..];
            }
            None => {
                out.push_str(&rest[start..]);
                rest = "";
            }
        }
    }
    out.push_str(rest);
    out
}
