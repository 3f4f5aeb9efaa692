//! Taking the `[tuning]` section out of a tuning file's text, so that the
//! rest parses as a scenario with its line numbers unchanged.

/// Whether a table header line opens one of the `[tuning]` tables.
fn header_name(line: &str) -> Option<String> {
    let t = line.trim_start();
    if !t.starts_with('[') {
        return None;
    }
    let inner = t.trim_start_matches('[');
    let end = inner.find(']')?;
    Some(inner[..end].trim().trim_matches('"').to_string())
}

fn is_tuning_key(key: &str) -> bool {
    key == "tuning" || key.starts_with("tuning.") || key.starts_with("tuning ")
}

/// The text with the `[tuning]` tables' lines blanked (line numbers kept).
pub(super) fn blank_tuning(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_tuning = false;
    let mut before_any_header = true;
    for line in text.split_inclusive('\n') {
        let newline = if line.ends_with("\r\n") {
            "\r\n"
        } else if line.ends_with('\n') {
            "\n"
        } else {
            ""
        };
        if let Some(name) = header_name(line) {
            before_any_header = false;
            in_tuning = is_tuning_key(&name);
        }
        let top_level_tuning_key = before_any_header && {
            let t = line.trim_start();
            is_tuning_key(t.split('=').next().unwrap_or("").trim())
        };
        if in_tuning || top_level_tuning_key {
            out.push_str(newline);
        } else {
            out.push_str(line);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blanking_keeps_every_other_line_in_place() {
        let text = "a = 1\n[tuning]\nseed = 2\n[tuning.parameters]\nx = [1, 2]\n[b]\nc = 3\n[[d]]\ne = 4\n";
        let blanked = blank_tuning(text);
        assert_eq!(blanked, "a = 1\n\n\n\n\n[b]\nc = 3\n[[d]]\ne = 4\n");
        assert_eq!(blank_tuning("tuning.seed = 1\nx = 2\n"), "\nx = 2\n");
        // A table merely named like it is kept.
        assert_eq!(blank_tuning("[tunings]\nx = 1\n"), "[tunings]\nx = 1\n");
    }
}
