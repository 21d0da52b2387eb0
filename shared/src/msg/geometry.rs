//! Messages of the geometry service (`geometry/...`): the part list and a part's model.

use crate::ids::PartId;
use crate::part::PartModel;
use serde::{Deserialize, Serialize};

/// Request payload of `geometry/parts` (may be empty).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ListPartsRequest {}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PartSummary {
    pub id: PartId,
    pub version: u64,
    pub name: String,
    pub size_mm: [f64; 2],
    pub thickness_mm: f64,
}

/// Reply of `geometry/parts`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PartList {
    pub parts: Vec<PartSummary>,
}

/// Reply of `geometry/part/<part>`: the projected part.
pub type PartReply = PartModel;
