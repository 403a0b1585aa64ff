//! The side panel's sections: each desktop feature adds its own with
//! [`AddPanelSection::add_panel_section`], a system drawing into the panel's `Ui`, and the panel
//! runs them top to bottom by their place. Taking a feature's plugin out takes its section out.

use bevy::ecs::system::SystemId;
use bevy::prelude::*;
use bevy_egui::egui;

/// A section: a system given the panel's scrolling `Ui` to draw into.
pub type SectionSystem = SystemId<InMut<'static, egui::Ui>>;

/// Where the core sections sit; a feature's section goes between them.
pub mod place {
    pub const LOADED: u32 = 0;
    pub const VIEW: u32 = 10;
    pub const RENDERING: u32 = 20;
    pub const SURFACES: u32 = 30;
    pub const SEGMENTATION: u32 = 40;
    pub const SLICES: u32 = 50;
    pub const WINDOW_LEVEL: u32 = 60;
    pub const FRAME_TIME: u32 = 100;
}

/// The sections in the order they are drawn.
#[derive(Resource, Default)]
pub struct PanelSections(Vec<(u32, SectionSystem)>);

impl PanelSections {
    pub fn in_order(&self) -> Vec<SectionSystem> {
        self.0.iter().map(|&(_, id)| id).collect()
    }
}

pub trait AddPanelSection {
    /// Draw `section` in the side panel at `place` (see [`place`]).
    fn add_panel_section<M>(
        &mut self,
        place: u32,
        section: impl IntoSystem<InMut<'static, egui::Ui>, (), M> + 'static,
    ) -> &mut Self;
}

impl AddPanelSection for App {
    fn add_panel_section<M>(
        &mut self,
        place: u32,
        section: impl IntoSystem<InMut<'static, egui::Ui>, (), M> + 'static,
    ) -> &mut Self {
        let id = self.world_mut().register_system(section);
        let mut sections = self.world_mut().get_resource_or_init::<PanelSections>();
        sections.0.push((place, id));
        // Stable: sections at one place keep the order they were added in.
        sections.0.sort_by_key(|&(place, _)| place);
        self
    }
}
