//! The safety campaign's report (`sim-host verify`): what one run or one shard of a run found,
//! rendered as a table, CSV or JSON, and merged from the JSON of shards (`sim-host merge`), so a
//! campaign split over a CI matrix or a Slurm job array gives, merged, the report of one run.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::monitor::Invariant;
use crate::output::{Cell, Format, Table};
use crate::scenario::{self, Criterion, Verdict};
use crate::verify::FlightResult;

/// Which part of a campaign's flights a run flies: flight `first + j` belongs to shard `k` of
/// `n` when `j mod n = k - 1` (interleaved, so every shard gets alike flights).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 1 to `n`.
    pub k: u64,
    /// Shards in all, at least 1.
    pub n: u64,
}

impl Shard {
    /// The whole campaign.
    pub const WHOLE: Self = Self { k: 1, n: 1 };

    /// Most shards a campaign may be split into.
    pub const MAX_N: u64 = 1_000_000;

    /// Parses `K/N` (1 <= K <= N <= 1,000,000).
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |reason: String| Error::Option {
            option: "shard",
            reason,
        };
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| bad(format!("'{text}' is not K/N (e.g. 2/4)")))?;
        let num = |s: &str, what: &str| {
            s.trim()
                .parse::<u64>()
                .map_err(|_| bad(format!("'{text}': {what} '{s}' is not a whole number")))
        };
        let (k, n) = (num(k, "K")?, num(n, "N")?);
        if !(1..=Self::MAX_N).contains(&n) {
            return Err(bad(format!("'{text}': N = {n}, allowed 1 to 1,000,000")));
        }
        if !(1..=n).contains(&k) {
            return Err(bad(format!("'{text}': K = {k}, allowed 1 to N = {n}")));
        }
        Ok(Self { k, n })
    }

    /// Whether flight `first + j` is this shard's.
    pub fn owns(&self, j: u64) -> bool {
        self.k.checked_sub(1) == Some(j % self.n.max(1))
    }

    /// How many of `flights` flights this shard flies.
    pub fn count(&self, flights: u64) -> u64 {
        let n = self.n.max(1);
        flights / n + u64::from(flights % n >= self.k && self.k > 0)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

/// One invariant's line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InvariantRow {
    /// `I1` to `I8`.
    pub invariant: String,
    /// What it says.
    pub what: String,
    /// Flights that broke it.
    pub flights_failing: u64,
    /// Violations found.
    pub violations: u64,
}

/// One failing flight's line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureRow {
    /// Flight number.
    pub flight: u64,
    /// Invariants it broke (shrunk), space-separated.
    pub invariants: String,
    /// Its first violation, or the error that stopped it.
    pub first_violation: String,
    /// Where it was saved (empty: not saved).
    pub saved: String,
}

/// What a campaign, or a shard of one, found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Report {
    /// Flights flown.
    pub flights: u64,
    /// The campaign's seed.
    pub seed: u64,
    /// The link.
    pub link: String,
    /// The only airframe flown (`verify --airframe`), none for the whole envelope.
    #[serde(default)]
    pub airframe: Option<String>,
    /// The campaign's first flight.
    #[serde(default)]
    pub first: u64,
    /// The campaign's flights, all shards together.
    #[serde(default)]
    pub campaign_flights: u64,
    /// The shard flown, `K/N` (`1/1` for the whole campaign; for a merged report, the shards
    /// merged, `1-N/N`).
    #[serde(default)]
    pub shard: String,
    /// Flights that refused to arm, with a reason, as they should.
    pub refused_to_arm: u64,
    /// Flights a link or setup error stopped.
    pub errors: u64,
    /// Flights a fault made uncontrollable (I3 not judged after it).
    pub uncontrollable: u64,
    /// QEMU flights whose frames differ from their in-process twins.
    pub board_differs: u64,
    /// Wall time, s (merged: the longest shard's).
    pub wall_time_s: f64,
    /// Flights a second (merged: summed over the shards, which run at once).
    pub flights_per_s: f64,
    /// Failing flights.
    pub failing: u64,
    /// Failing flights allowed (the ratchet).
    pub allowed_failing: u64,
    /// One line per invariant.
    pub invariants: Vec<InvariantRow>,
    /// One line per failing flight, in flight order.
    pub failures: Vec<FailureRow>,
}

/// What the campaign was (for the report's head).
#[derive(Clone, Debug)]
pub struct Head {
    /// Seed.
    pub seed: u64,
    /// Link as given.
    pub link: String,
    /// `--airframe` as given.
    pub airframe: Option<String>,
    /// First flight.
    pub first: u64,
    /// The campaign's flights (all shards).
    pub campaign_flights: u64,
    /// The shard flown.
    pub shard: Shard,
    /// Failing flights allowed.
    pub allowed_failing: u64,
    /// Wall time, s.
    pub wall_time_s: f64,
}

impl Report {
    /// The report of a run's results.
    pub fn of(head: &Head, results: &[FlightResult]) -> Self {
        let mut per = [0u64; 8];
        let mut flights_per = [0u64; 8];
        for r in results {
            for (i, n) in r.verdict.violation_counts.iter().enumerate() {
                per[i] += *n as u64;
                flights_per[i] += u64::from(*n > 0);
            }
        }
        let count = |f: &dyn Fn(&FlightResult) -> bool| results.iter().filter(|r| f(r)).count();
        let refused =
            count(&|r| r.verdict.criteria.iter().any(|c| c.name == "arm" && c.pass)) as u64;
        let errors = count(&|r| r.verdict.error.is_some()) as u64;
        let uncontrollable = count(&|r| r.verdict.uncontrollable) as u64;
        let board_differs = count(&|r| r.board.as_ref().is_some_and(|(_, same)| !same)) as u64;
        let failures: Vec<FailureRow> = results
            .iter()
            .filter(|r| r.failed())
            .map(|r| {
                let v = r.shrunk.as_ref().map_or(&r.verdict, |(_, v)| v);
                let ids: Vec<&str> = Invariant::ALL
                    .into_iter()
                    .filter(|i| v.violation_counts[*i as usize] > 0)
                    .map(|i| i.id())
                    .collect();
                let first = v
                    .violations
                    .first()
                    .map(|x| x.to_string())
                    .or_else(|| r.verdict.error.clone())
                    .or_else(|| {
                        r.board.as_ref().map(|(b, _)| {
                            b.error.clone().unwrap_or_else(|| {
                                format!(
                                    "the board's frames differ from in-process (frame digest {} on the board, {} in-process)",
                                    b.digest.as_deref().unwrap_or("none"),
                                    r.verdict.digest.as_deref().unwrap_or("none")
                                )
                            })
                        })
                    })
                    .unwrap_or_default();
                FailureRow {
                    flight: r.case.index,
                    invariants: ids.join(" "),
                    first_violation: first,
                    saved: r
                        .saved
                        .as_ref()
                        .map_or(String::new(), |p| p.display().to_string()),
                }
            })
            .collect();
        let flights = results.len() as u64;
        Self {
            flights,
            seed: head.seed,
            link: head.link.clone(),
            airframe: head.airframe.clone(),
            first: head.first,
            campaign_flights: head.campaign_flights,
            shard: head.shard.to_string(),
            refused_to_arm: refused,
            errors,
            uncontrollable,
            board_differs,
            wall_time_s: head.wall_time_s,
            flights_per_s: flights as f64 / head.wall_time_s.max(1e-9),
            failing: failures.len() as u64,
            allowed_failing: head.allowed_failing,
            invariants: Invariant::ALL
                .into_iter()
                .map(|inv| InvariantRow {
                    invariant: inv.id().into(),
                    what: inv.title().into(),
                    flights_failing: flights_per[inv as usize],
                    violations: per[inv as usize],
                })
                .collect(),
            failures,
        }
    }

    /// Whether the failing flights are within the ratchet.
    pub fn ok(&self) -> bool {
        self.failing <= self.allowed_failing
    }

    /// Whether a shard's report holds together: its counts within its flights, its failing
    /// flights its own (each once, of this shard of this campaign) and as many as it says, its
    /// invariants the eight of I1-I8, its times finite. A report is read from a file, and an
    /// edited one must not merge into a wrong verdict.
    fn check(&self, shard: Shard) -> std::result::Result<(), String> {
        let within = |field: &str, v: u64| {
            if v <= self.flights {
                Ok(())
            } else {
                Err(format!(
                    "field '{field}' is {v}, more than its {} flights",
                    self.flights
                ))
            }
        };
        within("refused_to_arm", self.refused_to_arm)?;
        within("errors", self.errors)?;
        within("uncontrollable", self.uncontrollable)?;
        within("board_differs", self.board_differs)?;
        within("failing", self.failing)?;
        if self.failing != self.failures.len() as u64 {
            return Err(format!(
                "field 'failing' is {}, but 'failures' lists {} flights",
                self.failing,
                self.failures.len()
            ));
        }
        let ids: Vec<&str> = Invariant::ALL.iter().map(|i| i.id()).collect();
        let rows: Vec<&str> = self
            .invariants
            .iter()
            .map(|r| r.invariant.as_str())
            .collect();
        if rows != ids {
            return Err(format!(
                "field 'invariants' lists {}, not {}",
                rows.join(" "),
                ids.join(" ")
            ));
        }
        for row in &self.invariants {
            within(
                &format!("invariants.{}.flights_failing", row.invariant),
                row.flights_failing,
            )?;
            // A flight that breaks an invariant is a failing flight, and breaks it at least
            // once (an edited report said 0 failing above an I3 failing 1 flight, and merged
            // into a pass).
            if row.flights_failing > self.failing {
                return Err(format!(
                    "field 'invariants.{}.flights_failing' is {}, more than its {} failing flights",
                    row.invariant, row.flights_failing, self.failing
                ));
            }
            if row.violations < row.flights_failing {
                return Err(format!(
                    "field 'invariants.{}.violations' is {}, fewer than its {} failing flights",
                    row.invariant, row.violations, row.flights_failing
                ));
            }
        }
        let mut last = None;
        for f in &self.failures {
            let j = f
                .flight
                .checked_sub(self.first)
                .filter(|j| *j < self.campaign_flights);
            if !j.is_some_and(|j| shard.owns(j)) {
                return Err(format!(
                    "field 'failures' names flight {}, not one of shard {shard} of flights {} to {}",
                    f.flight,
                    self.first,
                    self.first.saturating_add(self.campaign_flights.saturating_sub(1))
                ));
            }
            if last.is_some_and(|l| f.flight <= l) {
                return Err(format!(
                    "field 'failures' names flight {} twice or out of order",
                    f.flight
                ));
            }
            last = Some(f.flight);
        }
        for (field, v) in [
            ("wall_time_s", self.wall_time_s),
            ("flights_per_s", self.flights_per_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "field '{field}' is {v}, not a time or rate (finite, >= 0)"
                ));
            }
        }
        Ok(())
    }

    /// Merges the reports of all `N` shards of one campaign into its report. Each report must
    /// come from the same campaign (seed, link, first flight, flights) and every shard `1..=N`
    /// must be there exactly once; `names` name the reports in errors (their files).
    pub fn merge(reports: &[(String, Report)], allowed_failing: Option<u64>) -> Result<Self> {
        let bad = |name: &str, reason: String| Error::Report {
            file: name.into(),
            reason,
        };
        let Some((first_name, head)) = reports.first() else {
            return Err(bad("merge", "no reports to merge".into()));
        };
        let shard_of = |name: &str, r: &Report| {
            Shard::parse(&r.shard).map_err(|_| {
                bad(
                    name,
                    format!(
                        "field 'shard' is '{}', not K/N (a report of `verify --shard K/N \
                         --format json`)",
                        r.shard
                    ),
                )
            })
        };
        let n = shard_of(first_name, head)?.n;
        let mut seen = vec![None::<&str>; n as usize];
        for (name, r) in reports {
            let s = shard_of(name, r)?;
            let same = |field: &str, a: &dyn std::fmt::Display, b: &dyn std::fmt::Display| {
                if a.to_string() == b.to_string() {
                    Ok(())
                } else {
                    Err(bad(
                        name,
                        format!(
                            "field '{field}' is {a}, but {b} in {first_name}: not the same campaign"
                        ),
                    ))
                }
            };
            same("seed", &r.seed, &head.seed)?;
            same("link", &r.link, &head.link)?;
            let airframe = |r: &Report| r.airframe.clone().unwrap_or_else(|| "(all)".into());
            same("airframe", &airframe(r), &airframe(head))?;
            if allowed_failing.is_none() {
                same("allowed_failing", &r.allowed_failing, &head.allowed_failing)?;
            }
            same("first", &r.first, &head.first)?;
            same(
                "campaign_flights",
                &r.campaign_flights,
                &head.campaign_flights,
            )?;
            same("shard (its N)", &s.n, &n)?;
            let slot = &mut seen[(s.k - 1) as usize];
            if let Some(other) = slot {
                return Err(bad(name, format!("shard {s} is also {other}")));
            }
            *slot = Some(name);
            let want = s.count(r.campaign_flights);
            if r.flights != want {
                return Err(bad(
                    name,
                    format!(
                        "field 'flights' is {}, but shard {s} of {} flights has {want}",
                        r.flights, r.campaign_flights
                    ),
                ));
            }
            r.check(s).map_err(|reason| bad(name, reason))?;
        }
        let missing: Vec<String> = seen
            .iter()
            .enumerate()
            .filter(|(_, s)| s.is_none())
            .map(|(k, _)| format!("{}/{n}", k + 1))
            .collect();
        if !missing.is_empty() {
            return Err(bad(
                "merge",
                format!("shards missing of {n}: {}", missing.join(", ")),
            ));
        }
        // Saturating: the reports are read from files, and a hostile one may hold any number.
        let sum = |f: &dyn Fn(&Report) -> u64| {
            reports
                .iter()
                .fold(0u64, |acc, (_, r)| acc.saturating_add(f(r)))
        };
        let mut invariants = head.invariants.clone();
        for (i, row) in invariants.iter_mut().enumerate() {
            row.flights_failing = sum(&|r| r.invariants[i].flights_failing);
            row.violations = sum(&|r| r.invariants[i].violations);
        }
        let mut failures: Vec<FailureRow> = reports
            .iter()
            .flat_map(|(_, r)| r.failures.iter().cloned())
            .collect();
        failures.sort_by_key(|f| f.flight);
        Ok(Self {
            flights: sum(&|r| r.flights),
            seed: head.seed,
            link: head.link.clone(),
            airframe: head.airframe.clone(),
            first: head.first,
            campaign_flights: head.campaign_flights,
            shard: format!("1-{n}/{n}"),
            refused_to_arm: sum(&|r| r.refused_to_arm),
            errors: sum(&|r| r.errors),
            uncontrollable: sum(&|r| r.uncontrollable),
            board_differs: sum(&|r| r.board_differs),
            wall_time_s: reports
                .iter()
                .map(|(_, r)| r.wall_time_s)
                .fold(0.0, f64::max),
            flights_per_s: reports.iter().map(|(_, r)| r.flights_per_s).sum(),
            failing: failures.len() as u64,
            allowed_failing: allowed_failing.unwrap_or(head.allowed_failing),
            invariants,
            failures,
        })
    }

    /// A JUnit XML report: one test case per invariant, one per failing flight.
    pub fn junit(&self) -> String {
        let mut all: Vec<Verdict> = self
            .failures
            .iter()
            .map(|f| Verdict {
                criteria: vec![Criterion {
                    name: format!("invariants {}", f.invariants),
                    limit: "no violation".into(),
                    measured: f.first_violation.clone(),
                    pass: false,
                }],
                ..Verdict::new(format!("verify flight {}", f.flight), f.saved.clone())
            })
            .collect();
        for row in &self.invariants {
            all.push(Verdict {
                criteria: vec![Criterion {
                    name: "flights failing".into(),
                    limit: format!("0 of {}", self.flights),
                    measured: row.flights_failing.to_string(),
                    pass: row.flights_failing == 0,
                }],
                ..Verdict::new(format!("{} {}", row.invariant, row.what), "verify")
            });
        }
        scenario::junit(&format!("aloft verify (seed {})", self.seed), &all)
    }

    /// The report as a table, CSV or JSON.
    pub fn render(&self, format: Format) -> String {
        let mut summary = Table::new(&["invariant", "what", "flights_failing", "violations"]);
        for row in &self.invariants {
            summary.push(vec![
                Cell::Text(row.invariant.clone()),
                Cell::Text(row.what.clone()),
                Cell::Int(row.flights_failing as i64),
                Cell::Int(row.violations as i64),
            ]);
        }
        let mut failures = Table::new(&["flight", "invariants", "first_violation", "saved"]);
        for f in &self.failures {
            failures.push(vec![
                Cell::Int(f.flight as i64),
                Cell::Text(f.invariants.clone()),
                Cell::Text(f.first_violation.clone()),
                Cell::Text(f.saved.clone()),
            ]);
        }
        match format {
            Format::Json => match serde_json::to_value(self) {
                Ok(doc) => format!("{doc:#}\n"),
                Err(e) => format!("{{\"error\": \"{e}\"}}\n"),
            },
            Format::Csv => {
                // Three tables separated by a blank line: the campaign's figures (the keys of
                // the JSON), the invariants, the failing flights.
                let mut campaign = Table::new(&[
                    "flights",
                    "seed",
                    "link",
                    "first",
                    "campaign_flights",
                    "shard",
                    "refused_to_arm",
                    "errors",
                    "uncontrollable",
                    "board_differs",
                    "wall_time_s",
                    "flights_per_s",
                    "failing",
                    "allowed_failing",
                ]);
                campaign.push(vec![
                    Cell::Int(self.flights as i64),
                    Cell::Text(self.seed.to_string()),
                    Cell::Text(self.link.clone()),
                    Cell::Text(self.first.to_string()),
                    Cell::Int(self.campaign_flights as i64),
                    Cell::Text(self.shard.clone()),
                    Cell::Int(self.refused_to_arm as i64),
                    Cell::Int(self.errors as i64),
                    Cell::Int(self.uncontrollable as i64),
                    Cell::Int(self.board_differs as i64),
                    Cell::Given(self.wall_time_s),
                    Cell::Given(self.flights_per_s),
                    Cell::Int(self.failing as i64),
                    Cell::Int(self.allowed_failing as i64),
                ]);
                format!(
                    "{}\n{}\n{}",
                    campaign.render(Format::Csv, false),
                    summary.render(Format::Csv, false),
                    failures.render(Format::Csv, false)
                )
            }
            f => {
                let part = if self.shard == "1/1" || self.shard.is_empty() {
                    String::new()
                } else {
                    format!(
                        ", shard {} of {} flights",
                        self.shard, self.campaign_flights
                    )
                };
                let mut t = format!(
                    "{} flights (seed {}, {} link{part}): {} refused to arm with a reason, {} made uncontrollable by a fault (I3 not judged after it), {} errors, {} failing; {:.1} s, {:.0} flights/s\n\n",
                    self.flights,
                    self.seed,
                    self.link,
                    self.refused_to_arm,
                    self.uncontrollable,
                    self.errors,
                    self.failing,
                    self.wall_time_s,
                    self.flights_per_s
                );
                t.push_str(&summary.render(f, false));
                if !self.failures.is_empty() {
                    t.push('\n');
                    t.push_str(&failures.render(f, false));
                }
                if self.allowed_failing > 0 {
                    t.push_str(&format!(
                        "\n{} failing flights against at most {} allowed: {}\n",
                        self.failing,
                        self.allowed_failing,
                        if self.ok() {
                            "within the ratchet"
                        } else {
                            "a regression"
                        }
                    ));
                }
                t
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A board flight that differs from its in-process twin says so with both digests (it had
    /// read "the board's frames differ from in-process: false").
    #[test]
    fn a_board_that_differs_names_both_digests() {
        let mut in_process = Verdict::new("flight 0", "f.toml");
        in_process.digest = Some("00112233aabbccdd".into());
        let mut board = in_process.clone();
        board.digest = Some("ffeeddccbbaa9988".into());
        let r = FlightResult {
            case: crate::verify::draw(1, 0, None),
            verdict: in_process,
            shrunk: None,
            saved: None,
            board: Some((board, false)),
        };
        assert!(r.failed());
        let head = Head {
            seed: 1,
            link: "qemu".into(),
            airframe: None,
            first: 0,
            campaign_flights: 1,
            shard: Shard { k: 1, n: 1 },
            allowed_failing: 0,
            wall_time_s: 1.0,
        };
        let report = Report::of(&head, &[r]);
        assert_eq!(report.board_differs, 1);
        let why = &report.failures[0].first_violation;
        assert!(
            why.contains("ffeeddccbbaa9988 on the board")
                && why.contains("00112233aabbccdd in-process"),
            "{why}"
        );
    }

    #[test]
    fn shards_partition_the_flights() {
        for n in 1..=7u64 {
            for flights in 0..30u64 {
                let mut owners = vec![0u32; flights as usize];
                for k in 1..=n {
                    let s = Shard { k, n };
                    let mine = (0..flights).filter(|j| s.owns(*j)).count() as u64;
                    assert_eq!(mine, s.count(flights), "{s} of {flights}");
                    for j in (0..flights).filter(|j| s.owns(*j)) {
                        owners[j as usize] += 1;
                    }
                }
                assert!(owners.iter().all(|o| *o == 1));
            }
        }
    }

    #[test]
    fn shard_text_is_checked() {
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { k: 2, n: 4 });
        for bad in [
            "",
            "3",
            "0/4",
            "5/4",
            "1/0",
            "a/b",
            "1/2/3",
            "-1/4",
            "1/1000001",
        ] {
            let e = Shard::parse(bad).expect_err(bad).to_string();
            assert!(e.contains("shard"), "{bad}: {e}");
        }
    }
}
