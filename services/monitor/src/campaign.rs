//! A campaign (`rfa campaign --rerun ...`) in Rerun: the seed paper's
//! experiment as a researcher watches it.
//!
//! Entity tree (`docs/monitoring.md`), every series per case on the `trial`
//! timeline:
//! - `campaign/table`: TextDocument, the paper's table as it fills (each
//!   case's simulated, predicted and paper rows, as `rfa campaign` prints);
//! - `campaign/final_error_mm/case_<n>`: Scalars, each trial's largest
//!   outline error, beside `campaign/predicted_p99_mm/case_<n>` (the
//!   solver's predicted 99 % error) and `campaign/located_within_mm` (the
//!   success bound);
//! - `campaign/after/<axis>/case_<n>`: Scalars, the After error per trial
//!   (x_mm, y_mm, z_mm, rx_mrad, ry_mrad, rz_mrad);
//! - `campaign/log`: TextLog, every trial that did not locate and hold.

use crate::layout::{Layout, Node, View};
use crate::recorder::{Recorder, RerunMode};
use rfa_shared::pose::PoseError6;

/// One simulated trial of a case, as the campaign measured it (mm, rad).
#[derive(Debug, Clone)]
pub struct CampaignTrial {
    pub trial: u64,
    /// Held and within the campaign's `located_within_mm`.
    pub located: bool,
    /// Why not, when not.
    pub reason: Option<String>,
    pub after: PoseError6,
    pub final_error_mm: f64,
}

/// The layout of a campaign: the table and the trials that did not
/// locate on the left, the errors per trial by quantity on the right.
fn campaign_layout() -> Layout {
    let after = |axis: &str, unit: &str| {
        View::time_series(
            &format!("After {axis} per trial ({unit})"),
            &format!("campaign/after/{}", axis_entity(axis, unit)),
        )
    };
    Layout {
        root: Node::horizontal(
            "Campaign",
            &[0.45, 0.55],
            vec![
                Node::vertical(
                    "Table",
                    &[0.65, 0.35],
                    vec![
                        View::text_document("The paper's table, as it fills", "campaign/table").into(),
                        View::text_log("Trials that did not locate", "campaign/log").into(),
                    ],
                ),
                Node::vertical(
                    "Errors",
                    &[],
                    vec![
                        View::time_series("Final error per trial (mm): simulated, predicted 99 %, bound", "campaign")
                            .with_contents([
                                "+ /campaign/final_error_mm/**",
                                "+ /campaign/predicted_p99_mm/**",
                                "+ /campaign/located_within_mm",
                            ])
                            .into(),
                        after("X", "mm").into(),
                        after("Y", "mm").into(),
                        after("Rot Z", "mrad").into(),
                    ],
                ),
            ],
        ),
        timeline: "trial",
    }
}

fn axis_entity(axis: &str, unit: &str) -> String {
    let a = if axis == "Rot Z" { "rz".to_string() } else { axis.to_lowercase() };
    format!("{a}_{unit}")
}

/// A campaign's recording; closed (an `.rrd` gets its footer) on drop
/// (the recorder's) or [`CampaignRecording::close`].
pub struct CampaignRecording {
    recorder: Recorder,
}

impl CampaignRecording {
    /// # Errors
    /// The recording cannot be opened where `mode` says (file, viewer).
    pub fn new(mode: &RerunMode) -> Result<CampaignRecording, crate::recorder::RecorderError> {
        Ok(CampaignRecording { recorder: Recorder::open(mode, "campaign", Some(&campaign_layout()))? })
    }

    pub fn is_on(&self) -> bool {
        self.recorder.is_on()
    }

    /// Logs one finished case: its trials in order, its prediction beside
    /// them, and the table so far (`table_text`, monospace).
    pub fn log_case(
        &self,
        case: u32,
        trials: &[CampaignTrial],
        predicted_p99_mm: Option<f64>,
        located_within_mm: f64,
        table_text: &str,
    ) {
        let Some(rec) = &self.recorder.rec else { return };
        let c = format!("case_{case}");
        for t in trials {
            rec.set_time_sequence("trial", t.trial as i64);
            for (axis, v) in crate::recorder::axes(&t.after) {
                let _ = rec.log(format!("campaign/after/{axis}/{c}"), &rerun::Scalars::new([v]));
            }
            let _ = rec.log(format!("campaign/final_error_mm/{c}"), &rerun::Scalars::new([t.final_error_mm]));
            if let Some(p) = predicted_p99_mm {
                let _ = rec.log(format!("campaign/predicted_p99_mm/{c}"), &rerun::Scalars::new([p]));
            }
            let _ = rec.log("campaign/located_within_mm", &rerun::Scalars::new([located_within_mm]));
            if !t.located {
                let why = t.reason.as_deref().unwrap_or("not located");
                let _ = rec.log(
                    "campaign/log",
                    &rerun::TextLog::new(format!("case {case}, trial {}: {why}", t.trial))
                        .with_level(rerun::TextLogLevel::WARN),
                );
            }
        }
        let _ = rec.log("campaign/table", &rerun::TextDocument::from_markdown(format!("```text\n{table_text}\n```")));
    }

    pub fn close(&mut self) {
        self.recorder.close();
    }
}
