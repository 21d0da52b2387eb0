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

/// The layout of a campaign: the table, then the errors per trial.
fn campaign_blueprint() -> rerun::blueprint::Blueprint {
    use rerun::blueprint::{Blueprint, Horizontal, TextDocumentView, TextLogView, TimeSeriesView, Vertical};
    Blueprint::new(Horizontal::new([
        Vertical::new([
            TextDocumentView::new("The paper's table, as it fills").with_origin("campaign/table").into(),
            TextLogView::new("Trials that did not locate").with_origin("campaign/log").into(),
        ])
        .into(),
        Vertical::new([
            TimeSeriesView::new("Final error per trial (mm): simulated, predicted 99 %, bound")
                .with_contents([
                    "campaign/final_error_mm/**",
                    "campaign/predicted_p99_mm/**",
                    "campaign/located_within_mm",
                ])
                .into(),
            TimeSeriesView::new("After X per trial (mm)").with_origin("campaign/after/x_mm").into(),
            TimeSeriesView::new("After Y per trial (mm)").with_origin("campaign/after/y_mm").into(),
            TimeSeriesView::new("After Rot Z per trial (mrad)").with_origin("campaign/after/rz_mrad").into(),
        ])
        .into(),
    ]))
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
        Ok(CampaignRecording { recorder: Recorder::open(mode, "campaign", campaign_blueprint())? })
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
