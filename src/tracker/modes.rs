//! Fusion modes and their models: which model each mode runs (the one table), what each mode
//! needs from the sensors, and the order of fall-backs when it cannot run (`docs/daemon.md`,
//! "Fusion modes and fall-backs").

use avi_ht_client::FusionMode;

use crate::inference::ContractModel;

/// The three models a daemon may load.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    Fused,
    Vision,
    Imu,
}

impl ModelKind {
    /// The model that runs in `mode`: the only place this is written.
    pub fn for_mode(mode: FusionMode) -> ModelKind {
        match mode {
            FusionMode::AviHt => ModelKind::Fused,
            FusionMode::Vision | FusionMode::Ekf => ModelKind::Vision,
            FusionMode::Imu => ModelKind::Imu,
        }
    }

    /// The name used in the config (`inference.<name>_model`) and in messages.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Fused => "fused",
            ModelKind::Vision => "vision",
            ModelKind::Imu => "imu",
        }
    }
}

/// What a mode needs besides its model.
fn needs(mode: FusionMode) -> (bool, bool) {
    // (a camera view, the glove)
    match mode {
        FusionMode::AviHt | FusionMode::Ekf => (true, true),
        FusionMode::Vision => (true, false),
        FusionMode::Imu => (false, true),
    }
}

/// The modes tried, in order, when `wanted` is configured.
pub fn fallback_order(wanted: FusionMode) -> &'static [FusionMode] {
    match wanted {
        FusionMode::AviHt => &[FusionMode::AviHt, FusionMode::Vision, FusionMode::Imu],
        FusionMode::Ekf => &[FusionMode::Ekf, FusionMode::Vision, FusionMode::Imu],
        FusionMode::Vision => &[FusionMode::Vision, FusionMode::AviHt, FusionMode::Imu],
        // IMU-only as configured runs IMU-only (the evaluation's "IMU-Tracker" row; the wrist is
        // held); it falls back to vision only when the glove is gone.
        FusionMode::Imu => &[FusionMode::Imu, FusionMode::Vision],
    }
}

/// The mode that runs now: the first of `wanted`'s fall-backs whose model is loaded
/// (`has_model`) and whose sensors are there.
pub fn choose_mode(
    wanted: FusionMode,
    has_model: impl Fn(ModelKind) -> bool,
    have_view: bool,
    glove_ok: bool,
) -> Option<FusionMode> {
    fallback_order(wanted).iter().copied().find(|&m| {
        let (view, glove) = needs(m);
        has_model(ModelKind::for_mode(m)) && (have_view || !view) && (glove_ok || !glove)
    })
}

/// The models a tracker may run; each is optional, the configured mode's is required.
#[derive(Default)]
pub struct Models {
    pub fused: Option<ContractModel>,
    pub vision: Option<ContractModel>,
    pub imu: Option<ContractModel>,
}

impl Models {
    pub fn get(&self, kind: ModelKind) -> Option<&ContractModel> {
        match kind {
            ModelKind::Fused => self.fused.as_ref(),
            ModelKind::Vision => self.vision.as_ref(),
            ModelKind::Imu => self.imu.as_ref(),
        }
    }

    pub fn get_mut(&mut self, kind: ModelKind) -> Option<&mut ContractModel> {
        match kind {
            ModelKind::Fused => self.fused.as_mut(),
            ModelKind::Vision => self.vision.as_mut(),
            ModelKind::Imu => self.imu.as_mut(),
        }
    }

    pub fn has(&self, kind: ModelKind) -> bool {
        self.get(kind).is_some()
    }

    /// The model `mode` runs.
    pub fn for_mode(&self, mode: FusionMode) -> Option<&ContractModel> {
        self.get(ModelKind::for_mode(mode))
    }

    pub fn for_mode_mut(&mut self, mode: FusionMode) -> Option<&mut ContractModel> {
        self.get_mut(ModelKind::for_mode(mode))
    }

    pub fn iter_mut(&mut self) -> impl Iterator<Item = &mut ContractModel> {
        [&mut self.fused, &mut self.vision, &mut self.imu].into_iter().flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL_MODELS: fn(ModelKind) -> bool = |_| true;

    #[test]
    fn each_mode_runs_its_model() {
        assert_eq!(ModelKind::for_mode(FusionMode::AviHt), ModelKind::Fused);
        assert_eq!(ModelKind::for_mode(FusionMode::Vision), ModelKind::Vision);
        assert_eq!(ModelKind::for_mode(FusionMode::Ekf), ModelKind::Vision);
        assert_eq!(ModelKind::for_mode(FusionMode::Imu), ModelKind::Imu);
    }

    #[test]
    fn with_every_sensor_and_model_the_configured_mode_runs() {
        for mode in FusionMode::ALL {
            assert_eq!(choose_mode(mode, ALL_MODELS, true, true), Some(mode));
        }
    }

    #[test]
    fn without_the_glove_the_fused_and_ekf_modes_fall_back_to_vision() {
        assert_eq!(choose_mode(FusionMode::AviHt, ALL_MODELS, true, false), Some(FusionMode::Vision));
        assert_eq!(choose_mode(FusionMode::Ekf, ALL_MODELS, true, false), Some(FusionMode::Vision));
        assert_eq!(choose_mode(FusionMode::Imu, ALL_MODELS, true, false), Some(FusionMode::Vision));
    }

    #[test]
    fn without_a_camera_everything_falls_back_to_the_imu_model() {
        for mode in FusionMode::ALL {
            assert_eq!(choose_mode(mode, ALL_MODELS, false, true), Some(FusionMode::Imu), "{mode:?}");
        }
    }

    #[test]
    fn with_no_sensor_nothing_runs() {
        for mode in FusionMode::ALL {
            assert_eq!(choose_mode(mode, ALL_MODELS, false, false), None, "{mode:?}");
        }
    }

    #[test]
    fn a_fall_back_whose_model_is_missing_is_skipped() {
        let no_vision = |k: ModelKind| k != ModelKind::Vision;
        // Fused without the glove would fall back to vision: without that model, nothing runs.
        assert_eq!(choose_mode(FusionMode::AviHt, no_vision, true, false), None);
        // Vision configured but not loaded: the fused model takes over while the glove is there.
        assert_eq!(choose_mode(FusionMode::Vision, no_vision, true, true), Some(FusionMode::AviHt));
        let only_imu = |k: ModelKind| k == ModelKind::Imu;
        assert_eq!(choose_mode(FusionMode::AviHt, only_imu, true, true), Some(FusionMode::Imu));
    }

    #[test]
    fn imu_only_never_falls_back_to_the_fused_model() {
        assert!(!fallback_order(FusionMode::Imu).contains(&FusionMode::AviHt));
        let no_vision = |k: ModelKind| k != ModelKind::Vision;
        assert_eq!(choose_mode(FusionMode::Imu, no_vision, true, false), None);
    }
}
