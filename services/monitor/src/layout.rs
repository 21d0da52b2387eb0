//! The viewer's layouts (Rerun blueprints), written as the blueprint
//! entities the viewer reads.
//!
//! The SDK's builder (`rerun::blueprint`) cannot, in 0.36, give a 3-D view
//! its camera or hide one entity of a view until a person switches it on;
//! both are plain blueprint entities (`view/<id>/EyeControls3D`,
//! `view/<id>/ViewContents/overrides/<entity>/visualizers`), so this module
//! writes the whole layout itself from the same archetypes the builder uses.
//!
//! Entry points: [`Layout`] (a tree of [`Node`]s: splits, tabs and
//! [`View`]s) and [`Layout::send`]. Ids are derived from the views' and
//! containers' names and places, so a layout is the same in every run and
//! a test can find a view by its name ([`crate::readback::views`]).

use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_sdk_types::blueprint::archetypes as bp;
use rerun::external::re_sdk_types::blueprint::components as bpc;

/// One 3-D view's camera: where it stands and what it looks at, in the
/// view's origin frame (mm), z up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eye {
    pub position_mm: [f32; 3],
    pub look_target_mm: [f32; 3],
}

/// A view of the layout.
#[derive(Debug, Clone)]
pub struct View {
    /// The viewer's class name: `3D`, `TimeSeries`, `TextLog`,
    /// `TextDocument`, `StateTimeline`.
    pub class: &'static str,
    pub name: String,
    /// Entity the view is drawn in (its frame for spatial views).
    pub origin: String,
    /// Query expressions (`$origin/**`, `+ path/**`, `- path/**`).
    pub contents: Vec<String>,
    pub eye: Option<Eye>,
    /// Entities shown only once a person switches them on (the eye icon in
    /// the blueprint panel).
    pub hidden: Vec<String>,
}

impl View {
    fn new(class: &'static str, name: &str, origin: &str) -> View {
        View {
            class,
            name: name.to_string(),
            origin: origin.to_string(),
            contents: vec!["$origin/**".to_string()],
            eye: None,
            hidden: Vec::new(),
        }
    }
    pub fn spatial_3d(name: &str, origin: &str) -> View {
        View::new("3D", name, origin)
    }
    pub fn time_series(name: &str, origin: &str) -> View {
        View::new("TimeSeries", name, origin)
    }
    pub fn text_log(name: &str, origin: &str) -> View {
        View::new("TextLog", name, origin)
    }
    pub fn text_document(name: &str, origin: &str) -> View {
        View::new("TextDocument", name, origin)
    }
    pub fn state_timeline(name: &str, origin: &str) -> View {
        View::new("StateTimeline", name, origin)
    }
    /// Replaces `$origin/**` by these query expressions.
    pub fn with_contents<S: Into<String>>(mut self, queries: impl IntoIterator<Item = S>) -> View {
        self.contents = queries.into_iter().map(Into::into).collect();
        self
    }
    pub fn with_eye(mut self, eye: Eye) -> View {
        self.eye = Some(eye);
        self
    }
    pub fn with_hidden(mut self, entity: &str) -> View {
        self.hidden.push(entity.to_string());
        self
    }
}

/// How a container arranges its children.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrange {
    /// Left to right, each child its share of the width.
    Horizontal,
    /// Top to bottom, each child its share of the height.
    Vertical,
    /// One child at a time, the first shown.
    Tabs,
}

/// A node of the layout tree.
#[derive(Debug, Clone)]
pub enum Node {
    Container { arrange: Arrange, name: String, shares: Vec<f32>, children: Vec<Node> },
    View(View),
}

impl Node {
    /// Children side by side, sized by `shares` (empty: equal).
    pub fn horizontal(name: &str, shares: &[f32], children: Vec<Node>) -> Node {
        Node::Container { arrange: Arrange::Horizontal, name: name.into(), shares: shares.into(), children }
    }
    pub fn vertical(name: &str, shares: &[f32], children: Vec<Node>) -> Node {
        Node::Container { arrange: Arrange::Vertical, name: name.into(), shares: shares.into(), children }
    }
    pub fn tabs(name: &str, children: Vec<Node>) -> Node {
        Node::Container { arrange: Arrange::Tabs, name: name.into(), shares: Vec::new(), children }
    }
}

impl From<View> for Node {
    fn from(v: View) -> Node {
        Node::View(v)
    }
}

/// A whole layout: the tree, and the timeline the time panel shows.
#[derive(Debug, Clone)]
pub struct Layout {
    pub root: Node,
    pub timeline: &'static str,
}

/// A name's stable 128-bit id (two FNV-1a passes), shaped as a version-4
/// UUID so the viewer reads it as one.
fn stable_id(key: &str) -> [u8; 16] {
    let fnv = |seed: u64| key.bytes().fold(seed, |h, b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3));
    let (a, b) = (fnv(0xcbf2_9ce4_8422_2325), fnv(0x8422_2325_cbf2_9ce4));
    let mut id = [0u8; 16];
    id[..8].copy_from_slice(&a.to_be_bytes());
    id[8..].copy_from_slice(&b.to_be_bytes());
    id[6] = (id[6] & 0x0f) | 0x40;
    id[8] = (id[8] & 0x3f) | 0x80;
    id
}

fn uuid_text(id: &[u8; 16]) -> String {
    let h: String = id.iter().map(|b| format!("{b:02x}")).collect();
    format!("{}-{}-{}-{}-{}", &h[..8], &h[8..12], &h[12..16], &h[16..20], &h[20..])
}

/// The blueprint entity of a node: `view/<id>` or `container/<id>`.
fn node_path(node: &Node, place: &str) -> (String, [u8; 16]) {
    match node {
        Node::View(v) => {
            let id = stable_id(&format!("view {place} {}", v.name));
            (format!("view/{}", uuid_text(&id)), id)
        }
        Node::Container { name, .. } => {
            let id = stable_id(&format!("container {place} {name}"));
            (format!("container/{}", uuid_text(&id)), id)
        }
    }
}

impl Layout {
    /// Every view of the layout, in tree order.
    pub fn views(&self) -> Vec<&View> {
        fn walk<'a>(n: &'a Node, out: &mut Vec<&'a View>) {
            match n {
                Node::View(v) => out.push(v),
                Node::Container { children, .. } => children.iter().for_each(|c| walk(c, out)),
            }
        }
        let mut out = Vec::new();
        walk(&self.root, &mut out);
        out
    }

    /// Sends the layout to `rec`'s viewer (or file), made active and the
    /// application's default.
    ///
    /// # Errors
    /// The blueprint stream could not be created (the SDK's error).
    pub fn send(&self, rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
        let app =
            rec.store_info().map(|i| i.application_id().clone()).unwrap_or_else(|| rerun::ApplicationId::from("rfa"));
        let (stream, storage) = rerun::RecordingStreamBuilder::new(app).blueprint().memory()?;
        // The viewer tells blueprint data by this timeline.
        stream.set_time_sequence("blueprint", 0);
        let (_, root) = log_node(&stream, &self.root, "root")?;
        let viewport = bp::ViewportBlueprint::new()
            .with_root_container(bpc::RootContainer(root.into()))
            .with_auto_layout(bpc::AutoLayout(false.into()))
            .with_auto_views(bpc::AutoViews(false.into()));
        stream.log("viewport", &viewport)?;
        // Room for the views: the side panels start collapsed.
        for panel in ["blueprint_panel", "selection_panel"] {
            stream.log(panel, &bp::PanelBlueprint::new().with_state(bpc::PanelState::Collapsed))?;
        }
        stream.log(
            "time_panel",
            &bp::TimePanelBlueprint::new()
                .with_state(bpc::PanelState::Collapsed)
                .with_timeline(bpc::TimelineName(self.timeline.into()))
                // Live: the views show the latest data as it arrives.
                .with_play_state(bpc::PlayState::Following),
        )?;
        let msgs = storage.take();
        let Some(blueprint_id) = msgs.first().map(|m| m.store_id().clone()) else { return Ok(()) };
        rec.send_blueprint(msgs, BlueprintActivationCommand { blueprint_id, make_active: true, make_default: true });
        Ok(())
    }
}

/// Logs `node` (at `place` in the tree) and its children; returns its
/// blueprint path and id.
fn log_node(
    stream: &rerun::RecordingStream,
    node: &Node,
    place: &str,
) -> rerun::RecordingStreamResult<(String, [u8; 16])> {
    let (path, id) = node_path(node, place);
    match node {
        Node::View(v) => {
            stream.log(
                format!("{path}/ViewContents"),
                &bp::ViewContents::new(v.contents.iter().map(|q| bpc::QueryExpression(q.as_str().into()))),
            )?;
            stream.log(
                path.clone(),
                &bp::ViewBlueprint::new(bpc::ViewClass(v.class.into()))
                    .with_display_name(rerun::components::Name(v.name.as_str().into()))
                    .with_space_origin(bpc::ViewOrigin(v.origin.as_str().into())),
            )?;
            if let Some(eye) = v.eye {
                stream.log(
                    format!("{path}/EyeControls3D"),
                    &bp::EyeControls3D::new()
                        .with_kind(bpc::Eye3DKind::Orbital)
                        .with_position(eye.position_mm)
                        .with_look_target(eye.look_target_mm)
                        .with_eye_up([0.0f32, 0.0, 1.0]),
                )?;
            }
            for entity in &v.hidden {
                let entity = entity.trim_start_matches('/');
                stream.log(
                    format!("{path}/ViewContents/overrides/{entity}/visualizers"),
                    &bp::EntityBehavior::new().with_visible(false),
                )?;
            }
        }
        Node::Container { arrange, name, shares, children } => {
            let mut included = Vec::new();
            for (i, child) in children.iter().enumerate() {
                let child_place = format!("{place}/{i}");
                let (child_path, _) = log_node(stream, child, &child_place)?;
                included.push(bpc::IncludedContent(rerun::EntityPath::from(child_path).to_string().into()));
            }
            let kind = match arrange {
                Arrange::Horizontal => bpc::ContainerKind::Horizontal,
                Arrange::Vertical => bpc::ContainerKind::Vertical,
                Arrange::Tabs => bpc::ContainerKind::Tabs,
            };
            let mut arch = bp::ContainerBlueprint::new(kind)
                .with_display_name(rerun::components::Name(name.as_str().into()))
                .with_contents(included);
            let share_values = shares.iter().map(|s| rerun::datatypes::Float32(*s));
            arch = match arrange {
                _ if shares.is_empty() => arch,
                Arrange::Horizontal => arch.with_col_shares(share_values.map(bpc::ColumnShare)),
                Arrange::Vertical => arch.with_row_shares(share_values.map(bpc::RowShare)),
                Arrange::Tabs => arch,
            };
            stream.log(path.clone(), &arch)?;
        }
    }
    Ok((path, id))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_stable_uuids_distinct_per_place() {
        let a = uuid_text(&stable_id("view root/0 Cell"));
        assert_eq!(a, uuid_text(&stable_id("view root/0 Cell")));
        assert_ne!(a, uuid_text(&stable_id("view root/1 Cell")));
        assert_eq!(a.len(), 36);
        assert_eq!(&a[14..15], "4", "{a}");
        assert!("89ab".contains(&a[19..20]), "{a}");
    }

    #[test]
    fn a_robot_is_framed_again_only_when_its_part_or_the_parts_outline_is_new() {
        let mut f = Framing::default();
        assert!(!f.frame("robot-a", "plate", None), "no outline known yet: nothing to frame on");
        assert!(f.frame("robot-a", "plate", Some([0.0, 0.0, 10.0, 5.0])));
        assert!(!f.frame("robot-a", "plate", Some([0.0, 0.0, 10.0, 5.0])));
        assert!(!f.frame("robot-a", "plate", None));
        assert!(f.frame("robot-b", "plate", None), "robot-b takes a part whose outline is known");
        assert!(f.frame("robot-a", "plate", Some([0.0, 0.0, 12.0, 5.0])), "the part was edited");
        assert_eq!(f.robot_parts.get("robot-b").map(String::as_str), Some("plate"));
    }
}

/// A box in a part's frame (mm): `[min_x, min_y, max_x, max_y]` of its outline.
pub type PartBox = [f64; 4];

/// The camera of a close-up on a part lying in the view's z = 0 plane:
/// from above, leaning back a little so the fingers' bodies show, far
/// enough that the whole outline and the fingers around it fit.
pub fn eye_on_part(b: &PartBox) -> Eye {
    let (cx, cy) = ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
    let size = (b[2] - b[0]).max(b[3] - b[1]).max(10.0) + 20.0;
    Eye {
        position_mm: [cx as f32, (cy - 0.45 * size) as f32, (1.2 * size) as f32],
        look_target_mm: [cx as f32, cy as f32, 0.0],
    }
}

/// The camera of the cell view: on the working area's centre, from its +x
/// side and above, far enough for the whole area.
pub fn eye_on_cell(area: &(nalgebra::Point3<f64>, nalgebra::Point3<f64>)) -> Eye {
    let (lo, hi) = area;
    let c = nalgebra::center(lo, hi);
    let e = (hi - lo).max().max(200.0);
    Eye {
        position_mm: [(c.x + 0.8 * e) as f32, (c.y + 0.25 * e) as f32, (c.z + 0.7 * e) as f32],
        look_target_mm: [c.x as f32, c.y as f32, c.z as f32],
    }
}

/// What the cell layout knows at the moment it is (re)sent.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Framing {
    /// Each part's outline box, once its model was fetched.
    pub part_boxes: std::collections::BTreeMap<String, PartBox>,
    /// The part each robot holds (or last held).
    pub robot_parts: std::collections::BTreeMap<String, String>,
}

impl Framing {
    /// Frames `robot`'s close-up on `part`: with `outline` (the part's box,
    /// when its model is drawn) it is recorded; without, the robot is framed
    /// on the part only once its box is known. Returns whether the framing
    /// changed, that is, whether the layout must be sent again.
    pub fn frame(&mut self, robot: &str, part: &str, outline: Option<PartBox>) -> bool {
        let mut changed = false;
        if let Some(b) = outline {
            changed |= self.part_boxes.insert(part.to_string(), b) != Some(b);
        }
        if self.part_boxes.contains_key(part) && self.robot_parts.get(robot).map(String::as_str) != Some(part) {
            self.robot_parts.insert(robot.to_string(), part.to_string());
            changed = true;
        }
        changed
    }
}

/// The layout of a job's recording (`docs/monitoring.md`): on the left the
/// cell from above and one close-up per robot in its part's planned frame;
/// on the right the job's state machine, the outline error per grasp, the
/// assembly error, the other series by unit and, in tabs, the log and the
/// grasp plans.
pub fn cell_layout(scene: &crate::scene::CellScene, framing: &Framing) -> Layout {
    let robots: Vec<&str> = scene.robots.iter().map(|(r, _)| r.as_str()).collect();
    let mut cell = View::spatial_3d("Cell (world, mm)", "cell").with_contents(
        std::iter::once("$origin/**".to_string())
            // The plan and the magnified error belong to the close-ups: at
            // the cell's scale they only hide the part.
            .chain(robots.iter().flat_map(|r| {
                [format!("- /cell/{r}/gripper/magnified/**"), format!("- /cell/{r}/gripper/nominal/**")]
            })),
    );
    if let Some(area) = scene.working_area() {
        cell = cell.with_eye(eye_on_cell(&area));
    }
    let close_ups: Vec<Node> = robots
        .iter()
        .map(|r| {
            let mut v = View::spatial_3d(
                &format!(
                    "{r}: the grasp in the planned part frame (mm; magenta: error x{})",
                    crate::recorder::ERROR_MAGNIFICATION
                ),
                &format!("cell/{r}/gripper/nominal"),
            )
            .with_contents([format!("+ /cell/{r}/gripper/**"), format!("- /cell/{r}/gripper/part/sheet")]);
            if let Some(b) = framing.robot_parts.get(*r).and_then(|p| framing.part_boxes.get(p)) {
                v = v.with_eye(eye_on_part(b));
            }
            v.into()
        })
        .collect();
    let per_robot = |leaf: &str| -> Vec<String> { robots.iter().map(|r| format!("+ /errors/{r}/{leaf}")).collect() };
    let axes = |unit: &str| -> Vec<String> {
        robots
            .iter()
            .flat_map(|r| {
                ["x", "y", "z"]
                    .map(|a| format!("+ /errors/{r}/after/{}{a}_{unit}", if unit == "mrad" { "r" } else { "" }))
            })
            .collect()
    };
    let spreads = |names: &[&str]| -> Vec<String> {
        robots.iter().flat_map(|r| names.iter().map(move |n| format!("+ /errors/{r}/spread/{n}"))).collect()
    };
    // One plans view per part grasped so far, framed on it; before any,
    // one over all plans.
    let mut plans: Vec<Node> = framing
        .part_boxes
        .iter()
        .map(|(part, b)| {
            View::spatial_3d(&format!("Grasp plans: {part} (part frame, mm)"), &format!("plans/{part}"))
                .with_hidden(&format!("plans/{part}/rejected"))
                .with_eye(eye_on_part(b))
                .into()
        })
        .collect();
    if plans.is_empty() {
        plans.push(View::spatial_3d("Grasp plans (part frame, mm)", "plans").into());
    }
    let mut bottom_tabs: Vec<Node> = vec![View::text_log("Log", "log").into()];
    bottom_tabs.extend(plans);
    Layout {
        root: Node::horizontal(
            "Job",
            &[0.6, 0.4],
            vec![
                Node::vertical(
                    "Cell and grasps",
                    &[0.5, 0.5],
                    vec![cell.into(), Node::horizontal("Close-ups", &[], close_ups)],
                ),
                Node::vertical(
                    "Status and errors",
                    &[0.14, 0.24, 0.2, 0.22, 0.2],
                    vec![
                        View::text_document("Job status", "status/job").into(),
                        View::time_series("Outline error after each grasp (mm)", "errors")
                            .with_contents(per_robot("final_mm"))
                            .into(),
                        View::time_series("Assembly error per trial (mm)", "errors")
                            .with_contents(["+ /errors/assembly_mm", "+ /errors/assembly_uncompensated_mm"])
                            .into(),
                        Node::tabs(
                            "More series",
                            vec![
                                View::time_series("After-grasp position error (mm)", "errors")
                                    .with_contents(axes("mm"))
                                    .into(),
                                View::time_series("After-grasp rotation error (mrad)", "errors")
                                    .with_contents(axes("mrad"))
                                    .into(),
                                View::time_series("Injected pose error before the grasp (mm)", "errors")
                                    .with_contents(per_robot("before_mm"))
                                    .into(),
                                View::time_series("Spread over the run (mm)", "errors")
                                    .with_contents(spreads(&crate::recorder::Spreads::MM))
                                    .into(),
                                View::time_series("Spread over the run (mrad)", "errors")
                                    .with_contents(spreads(&crate::recorder::Spreads::MRAD))
                                    .into(),
                                View::time_series("Cycle per trial (s)", "cycle").into(),
                            ],
                        ),
                        Node::tabs("Log and plans", bottom_tabs),
                    ],
                ),
            ],
        ),
        timeline: "trial",
    }
}

/// The layout of an offline solve (`rfa solve --rerun`): the part frame
/// from above, rejected candidates hidden until switched on.
pub fn solve_layout(part: &str, part_box: Option<&PartBox>) -> Layout {
    let mut v =
        View::spatial_3d("Grasps found (part frame, mm)", "plans").with_hidden(&format!("plans/{part}/rejected"));
    if let Some(b) = part_box {
        v = v.with_eye(eye_on_part(b));
    }
    Layout { root: Node::tabs("Solve", vec![v.into()]), timeline: "trial" }
}
