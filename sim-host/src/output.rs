//! Tabular output as an aligned table, CSV or JSON, with the column names scripts rely on.

use std::fmt::Write as _;

/// Output format of a data command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Default)]
pub enum Format {
    /// Aligned columns for people.
    #[default]
    Table,
    /// Comma-separated values with a header.
    Csv,
    /// A JSON array of objects (one object for single-record commands).
    Json,
    /// A GitHub-flavoured Markdown table (for reports and docs).
    Markdown,
}

/// Most decimals a number prints with (a cell read from a file may ask for any number: four
/// billion made the formatter panic in `merge`, found by an outside tester).
pub const MAX_DECIMALS: usize = 17;

/// One cell.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Cell {
    /// A number printed with this many decimals.
    Num(f64, usize),
    /// An input as it was given: every digit it has, in every format (a machine-readable row
    /// must say which input it answers, and 4.001 V is not 4.00 V).
    Given(f64),
    /// An integer.
    Int(i64),
    /// A boolean.
    Bool(bool),
    /// Text.
    Text(String),
    /// No value (empty in CSV, `null` in JSON, `-----` in the table, as in the paper).
    Empty,
}

impl Cell {
    /// A number, or empty when `None`.
    pub fn opt(x: Option<f64>, decimals: usize) -> Self {
        x.map_or(Cell::Empty, |v| Cell::Num(v, decimals))
    }

    fn plain(&self) -> String {
        match self {
            Cell::Num(v, d) => {
                let d = (*d).min(MAX_DECIMALS);
                format!("{v:.d$}")
            }
            // -0 is 0 (an input of -0 is the same value); 1e-300 in exponent form, not 300
            // digits (an outside tester's `ara --voltages 1e-300`).
            Cell::Given(v) => crate::spec::show(if *v == 0.0 { 0.0 } else { *v }),
            Cell::Int(i) => i.to_string(),
            Cell::Bool(b) => b.to_string(),
            Cell::Text(t) => t.clone(),
            Cell::Empty => String::new(),
        }
    }

    fn json(&self) -> serde_json::Value {
        match self {
            Cell::Num(v, d) => {
                // Round to the printed precision so JSON and CSV agree.
                let d = (*d).min(MAX_DECIMALS);
                let s = format!("{v:.d$}");
                s.parse::<f64>()
                    .ok()
                    .and_then(serde_json::Number::from_f64)
                    .map_or(serde_json::Value::Null, serde_json::Value::Number)
            }
            Cell::Given(v) => serde_json::Number::from_f64(if *v == 0.0 { 0.0 } else { *v })
                .map_or(serde_json::Value::Null, serde_json::Value::Number),
            Cell::Int(i) => serde_json::Value::from(*i),
            Cell::Bool(b) => serde_json::Value::Bool(*b),
            Cell::Text(t) => serde_json::Value::String(t.clone()),
            Cell::Empty => serde_json::Value::Null,
        }
    }
}

/// Rows under named columns.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// Column names (CSV header, JSON keys).
    pub columns: Vec<String>,
    /// Rows, each as long as `columns`.
    pub rows: Vec<Vec<Cell>>,
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

impl Table {
    /// A table with these columns and no rows.
    pub fn new(columns: &[&str]) -> Self {
        Self {
            columns: columns.iter().map(|c| c.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// One record (a struct serialized to a JSON object) as a one-row table: its fields are
    /// the columns, in their order, so that a report's columns are written down once, in its
    /// type. Numbers keep every digit (`decimals: None`) or are rounded for people; lists are
    /// joined with spaces.
    pub fn record(value: &serde_json::Value, decimals: Option<usize>) -> Self {
        let mut t = Self::default();
        let mut row = Vec::new();
        if let serde_json::Value::Object(map) = value {
            for (k, v) in map {
                t.columns.push(k.clone());
                row.push(Self::cell(v, decimals));
            }
        }
        t.rows.push(row);
        t
    }

    fn cell(v: &serde_json::Value, decimals: Option<usize>) -> Cell {
        use serde_json::Value as V;
        match v {
            V::Null => Cell::Empty,
            V::Bool(b) => Cell::Bool(*b),
            V::Number(n) => match (n.as_i64(), n.as_f64(), decimals) {
                (Some(i), _, _) => Cell::Int(i),
                (None, Some(x), Some(d)) => Cell::Num(x, d),
                (None, Some(x), None) => Cell::Given(x),
                (None, None, _) => Cell::Text(n.to_string()),
            },
            V::String(s) => Cell::Text(s.clone()),
            V::Array(items) => Cell::Text(
                items
                    .iter()
                    .map(|i| match i {
                        V::String(s) => s.clone(),
                        other => other.to_string(),
                    })
                    .collect::<Vec<_>>()
                    .join(" "),
            ),
            V::Object(_) => Cell::Text(v.to_string()),
        }
    }

    /// Adds a row.
    pub fn push(&mut self, row: Vec<Cell>) {
        debug_assert_eq!(row.len(), self.columns.len());
        self.rows.push(row);
    }

    /// Renders all rows in a format; `single` prints JSON as one object (first row).
    pub fn render(&self, format: Format, single: bool) -> String {
        match format {
            Format::Csv => {
                let mut out = self.columns.join(",");
                out.push('\n');
                for row in &self.rows {
                    let cells: Vec<String> = row.iter().map(|c| csv_field(&c.plain())).collect();
                    out.push_str(&cells.join(","));
                    out.push('\n');
                }
                out
            }
            Format::Json => {
                let objects: Vec<serde_json::Value> = self
                    .rows
                    .iter()
                    .map(|row| {
                        let map = self
                            .columns
                            .iter()
                            .zip(row)
                            .map(|(k, c)| (k.to_string(), c.json()))
                            .collect::<serde_json::Map<_, _>>();
                        serde_json::Value::Object(map)
                    })
                    .collect();
                let value = if single {
                    objects
                        .into_iter()
                        .next()
                        .unwrap_or(serde_json::Value::Null)
                } else {
                    serde_json::Value::Array(objects)
                };
                let mut s = serde_json::to_string_pretty(&value).unwrap_or_default();
                s.push('\n');
                s
            }
            Format::Markdown => {
                let row = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
                let mut out = row(self.columns.iter().map(|c| format!("`{c}`")).collect());
                let numeric = |i: usize| {
                    self.rows
                        .iter()
                        .any(|r| matches!(r.get(i), Some(Cell::Num(..) | Cell::Int(_))))
                };
                out.push_str(&row((0..self.columns.len())
                    .map(|i| if numeric(i) { "---:" } else { "---" }.to_string())
                    .collect()));
                for r in &self.rows {
                    out.push_str(&row(r
                        .iter()
                        .map(|c| match c {
                            Cell::Empty => "-----".to_string(),
                            other => other.plain().replace('|', "\\|"),
                        })
                        .collect()));
                }
                out
            }
            Format::Table => {
                let text: Vec<Vec<String>> = self
                    .rows
                    .iter()
                    .map(|r| {
                        r.iter()
                            .map(|c| match c {
                                Cell::Empty => "-----".to_string(),
                                other => other.plain(),
                            })
                            .collect()
                    })
                    .collect();
                let widths: Vec<usize> = (0..self.columns.len())
                    .map(|i| {
                        text.iter()
                            .map(|r| r[i].len())
                            .chain([self.columns[i].len()])
                            .max()
                            .unwrap_or(0)
                    })
                    .collect();
                let mut out = String::new();
                let line = |cells: &[String], out: &mut String| {
                    let parts: Vec<String> = cells
                        .iter()
                        .zip(&widths)
                        .map(|(c, w)| format!("{c:>w$}"))
                        .collect();
                    let _ = writeln!(out, "{}", parts.join("  ").trim_end());
                };
                let header: Vec<String> = self.columns.clone();
                line(&header, &mut out);
                for r in &text {
                    line(r, &mut out);
                }
                out
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        let mut t = Table::new(&["a", "b", "c"]);
        t.push(vec![Cell::Num(1.23456, 2), Cell::Empty, Cell::Bool(true)]);
        t.push(vec![
            Cell::Int(7),
            Cell::Text("x,y".into()),
            Cell::Bool(false),
        ]);
        t
    }

    #[test]
    fn csv_has_header_and_empty_cells() {
        assert_eq!(
            sample().render(Format::Csv, false),
            "a,b,c\n1.23,,true\n7,\"x,y\",false\n"
        );
    }

    #[test]
    fn json_uses_column_keys_and_null() {
        let v: serde_json::Value =
            serde_json::from_str(&sample().render(Format::Json, false)).unwrap();
        assert_eq!(v[0]["a"], 1.23);
        assert!(v[0]["b"].is_null());
        assert_eq!(v[1]["b"], "x,y");
        let one: serde_json::Value =
            serde_json::from_str(&sample().render(Format::Json, true)).unwrap();
        assert_eq!(one["c"], true);
    }

    #[test]
    fn markdown_is_a_pipe_table_with_numbers_right_aligned() {
        let s = sample().render(Format::Markdown, false);
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines[0], "| `a` | `b` | `c` |");
        assert_eq!(lines[1], "| ---: | --- | --- |");
        assert_eq!(lines[2], "| 1.23 | ----- | true |");
        assert_eq!(lines[3], "| 7 | x,y | false |");
    }

    /// An input is printed with every digit it has, in exponent form when it is tiny or huge
    /// (an outside tester's `ara --voltages 1e-300` printed 300 digits).
    #[test]
    fn a_given_input_keeps_its_digits_in_exponent_form_at_the_extremes() {
        assert_eq!(Cell::Given(4.001).plain(), "4.001");
        assert_eq!(Cell::Given(-0.0).plain(), "0");
        assert_eq!(Cell::Given(1e-300).plain(), "1e-300");
        assert_eq!(Cell::Given(2.5e20).plain(), "2.5e20");
        assert_eq!(Cell::Given(1e-300).plain().parse::<f64>(), Ok(1e-300));
    }

    #[test]
    fn table_marks_empty_cells_like_the_paper() {
        let s = sample().render(Format::Table, false);
        assert!(s.lines().nth(1).unwrap().contains("-----"));
    }
}
