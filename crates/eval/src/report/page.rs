//! The HTML that every report page shares: one self-contained document (no
//! network, the style inline), text escaping and tables. Used by the
//! comparison's `report.html` and by the sweep's.

/// The pages' style sheet.
const STYLE: &str = "body{font-family:sans-serif;margin:1.5em;color:#222}pre{background:#f6f6f6;padding:.8em;overflow-x:auto}\
.panels{display:flex;flex-wrap:wrap;gap:1em}canvas{border:1px solid #ccc;background:#fff}\
figure{margin:.5em 0}figure.plot svg{max-width:100%;height:auto}#step{width:480px}\
table{border-collapse:collapse;margin:.5em 0 1.5em}th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right;white-space:nowrap}\
th:first-child,td:first-child{text-align:left}th{background:#f0f0f0}";

/// `s` with the characters HTML gives a meaning to (`& < > "`) escaped.
pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `bytes` as a `data:` URI of type `mime`, base64-encoded (RFC 4648, with
/// padding): how a page embeds an image and stays self-contained.
pub(crate) fn data_uri(mime: &str, bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = format!("data:{mime};base64,");
    out.reserve(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(char::from(ALPHABET[(n >> (18 - 6 * k)) as usize & 63]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A whole page: `title` (plain text, escaped) as the title and the first
/// heading, then `body` (HTML) inside `<body {body_attributes}>`.
pub(crate) fn page(title: &str, body_attributes: &str, body: &str) -> String {
    let title = escape(title);
    let attributes = if body_attributes.is_empty() {
        String::new()
    } else {
        format!(" {body_attributes}")
    };
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{title}</title>\n<style>{STYLE}</style>\n</head>\n<body{attributes}>\n<h1>{title}</h1>\n{body}</body>\n</html>\n"
    )
}

/// A table of plain-text cells (escaped): `header`, then `rows`; the first
/// column is left-aligned (a row's name), the others right-aligned.
pub(crate) fn table(header: &[String], rows: &[Vec<String>]) -> String {
    let line = |tag: &str, cells: &[String]| {
        let cells: String = cells
            .iter()
            .map(|c| format!("<{tag}>{}</{tag}>", escape(c)))
            .collect();
        format!("<tr>{cells}</tr>\n")
    };
    let mut out = String::from("<table>\n<thead>\n");
    out.push_str(&line("th", header));
    out.push_str("</thead>\n<tbody>\n");
    for row in rows {
        out.push_str(&line("td", row));
    }
    out.push_str("</tbody>\n</table>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_page_escapes_its_title_and_tables_their_cells() {
        let html = page("a < b", "data-x=\"1\"", "<p>body</p>\n");
        assert!(html.contains("<title>a &lt; b</title>"));
        assert!(html.contains("<body data-x=\"1\">\n<h1>a &lt; b</h1>\n<p>body</p>\n</body>"));
        assert!(page("t", "", "").contains("<body>\n"));
        let t = table(
            &["name".into(), "x".into()],
            &[vec!["a&b".into(), "1".into()]],
        );
        assert!(t.contains("<tr><th>name</th><th>x</th></tr>"));
        assert!(t.contains("<tr><td>a&amp;b</td><td>1</td></tr>"));
    }

    #[test]
    fn data_uris_are_base64_with_padding() {
        // RFC 4648 section 10's test vectors.
        for (bytes, encoded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(
                data_uri("text/plain", bytes.as_bytes()),
                format!("data:text/plain;base64,{encoded}")
            );
        }
    }
}
