//! Vehicle parameters: the validated set ([`VehicleParams`], the paper's Table I and
//! our choices), the partial set a file writes (`[vehicle_defaults]`, a car's or a
//! flow's `overrides`) and its checks.

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::input::{Bound, Checker};

/// Parameters of one vehicle. All cars of the paper are identical (Section IV), so a
/// fleet has one set of defaults and cars override single keys where they differ.
///
/// [`Default`] gives the paper's values (Table I) and, where the paper gives none, ours,
/// as documented per field.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VehicleParams {
    /// `l_f`, GPS antenna to front bumper, m (Table I: 3).
    pub antenna_to_front_m: f64,
    /// `l_r`, GPS antenna to rear bumper, m (Table I: 2).
    pub antenna_to_rear_m: f64,
    /// `a_max`, maximum acceleration, m/s^2 (Table I: 3.5).
    pub a_max_mps2: f64,
    /// `d_max`, maximum deceleration as a positive magnitude, m/s^2 (Table I: -3.5).
    pub d_max_mps2: f64,
    /// Maximum jerk, m/s^3. Not in the paper; 2.0 is our choice for comfortable
    /// profiles.
    pub jerk_max_mps3: f64,
    /// Desired time headway `t_h` for Ego-EAD, s (Table I: 2).
    pub headway_ego_s: f64,
    /// Desired time headway `t_h` for Coop-EAD, s (Table I: 1).
    pub headway_coop_s: f64,
    /// `b_i`, braking factor, dimensionless (Table I: 1).
    pub braking_factor: f64,
    /// `d_safe`, minimum inter-vehicle gap, m (Table I: 2).
    pub d_safe_m: f64,
    /// Actuator delay, s. Table I's `tau` = 60 ms is actuator plus communication delay;
    /// the default channel latency is one 10 ms plant step, so the actuator gets 50 ms.
    pub actuator_delay_s: f64,
    /// `m`, vehicle mass, kg (ours: 1500, a mid-size passenger car).
    pub mass_kg: f64,
    /// `c_v` of Eq. 19, aerodynamic drag coefficient, N/(m/s)^2
    /// (ours: 0.5 * 1.2 kg/m^3 * Cd 0.30 * 2.2 m^2 = 0.396).
    pub drag_coeff_n_per_mps2: f64,
    /// `c_p` of Eq. 19, force linear in speed, N/(m/s) (ours: 0).
    pub linear_coeff_n_per_mps: f64,
    /// `d_m` of Eq. 19, mechanical drag, N (ours: rolling resistance
    /// 1500 kg * 9.81 m/s^2 * 0.010 = 147.15).
    pub mechanical_drag_n: f64,
    /// `R` of Eq. 19-21, effective ratio from brake torque to wheel force, 1/m
    /// (ours: 1 / 0.30 m wheel radius, 3.33).
    pub gear_ratio_per_m: f64,
    /// Emission model class for the emissions estimate (ours: `PC_petrol_Euro-4`; the
    /// paper uses MOVES, which we do not have).
    pub emission_class: String,
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams {
            antenna_to_front_m: 3.0,
            antenna_to_rear_m: 2.0,
            a_max_mps2: 3.5,
            d_max_mps2: 3.5,
            jerk_max_mps3: 2.0,
            headway_ego_s: 2.0,
            headway_coop_s: 1.0,
            braking_factor: 1.0,
            d_safe_m: 2.0,
            actuator_delay_s: 0.05,
            mass_kg: 1500.0,
            drag_coeff_n_per_mps2: 0.396,
            linear_coeff_n_per_mps: 0.0,
            mechanical_drag_n: 147.15,
            gear_ratio_per_m: 3.33,
            emission_class: "PC_petrol_Euro-4".to_string(),
        }
    }
}

impl VehicleParams {
    /// Bumper to bumper, m: `l_f + l_r`.
    pub fn length_m(&self) -> f64 {
        self.antenna_to_front_m + self.antenna_to_rear_m
    }
}

/// `[vehicle_defaults]` and a car's `overrides`: any subset of [`VehicleParams`]. Also
/// written out as a car's `overrides` (spans are then empty and unused).
#[derive(Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawParams {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    antenna_to_front_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    antenna_to_rear_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    a_max_mps2: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    d_max_mps2: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    jerk_max_mps3: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    headway_ego_s: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    headway_coop_s: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    braking_factor: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    d_safe_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    actuator_delay_s: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mass_kg: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    drag_coeff_n_per_mps2: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    linear_coeff_n_per_mps: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mechanical_drag_n: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    gear_ratio_per_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    emission_class: Option<Spanned<String>>,
}

impl RawParams {
    /// The numeric keys present, each with the bound it must respect.
    fn numbers(&self) -> Vec<(&'static str, &Spanned<f64>, Bound)> {
        use Bound::{NonNegative, Positive};
        let all = [
            ("antenna_to_front_m", &self.antenna_to_front_m, Positive),
            ("antenna_to_rear_m", &self.antenna_to_rear_m, Positive),
            ("a_max_mps2", &self.a_max_mps2, Positive),
            ("d_max_mps2", &self.d_max_mps2, Positive),
            ("jerk_max_mps3", &self.jerk_max_mps3, Positive),
            ("headway_ego_s", &self.headway_ego_s, Positive),
            ("headway_coop_s", &self.headway_coop_s, Positive),
            ("braking_factor", &self.braking_factor, Positive),
            ("d_safe_m", &self.d_safe_m, NonNegative),
            ("actuator_delay_s", &self.actuator_delay_s, NonNegative),
            ("mass_kg", &self.mass_kg, Positive),
            (
                "drag_coeff_n_per_mps2",
                &self.drag_coeff_n_per_mps2,
                NonNegative,
            ),
            (
                "linear_coeff_n_per_mps",
                &self.linear_coeff_n_per_mps,
                NonNegative,
            ),
            ("mechanical_drag_n", &self.mechanical_drag_n, NonNegative),
            ("gear_ratio_per_m", &self.gear_ratio_per_m, Positive),
        ];
        all.into_iter()
            .filter_map(|(name, value, bound)| value.as_ref().map(|v| (name, v, bound)))
            .collect()
    }

    /// `base` with every key present here replaced.
    pub(super) fn apply_to(&self, base: &VehicleParams) -> VehicleParams {
        fn set<T: Clone>(target: &mut T, value: &Option<Spanned<T>>) {
            if let Some(value) = value {
                *target = value.get_ref().clone();
            }
        }
        let mut p = base.clone();
        set(&mut p.antenna_to_front_m, &self.antenna_to_front_m);
        set(&mut p.antenna_to_rear_m, &self.antenna_to_rear_m);
        set(&mut p.a_max_mps2, &self.a_max_mps2);
        set(&mut p.d_max_mps2, &self.d_max_mps2);
        set(&mut p.jerk_max_mps3, &self.jerk_max_mps3);
        set(&mut p.headway_ego_s, &self.headway_ego_s);
        set(&mut p.headway_coop_s, &self.headway_coop_s);
        set(&mut p.braking_factor, &self.braking_factor);
        set(&mut p.d_safe_m, &self.d_safe_m);
        set(&mut p.actuator_delay_s, &self.actuator_delay_s);
        set(&mut p.mass_kg, &self.mass_kg);
        set(&mut p.drag_coeff_n_per_mps2, &self.drag_coeff_n_per_mps2);
        set(&mut p.linear_coeff_n_per_mps, &self.linear_coeff_n_per_mps);
        set(&mut p.mechanical_drag_n, &self.mechanical_drag_n);
        set(&mut p.gear_ratio_per_m, &self.gear_ratio_per_m);
        set(&mut p.emission_class, &self.emission_class);
        p
    }

    /// The keys in which `params` differs from `base`: what a car's `overrides` must
    /// hold so that `diff(base, p).apply_to(base) == p`.
    pub(super) fn diff(base: &VehicleParams, params: &VehicleParams) -> RawParams {
        fn changed<T: PartialEq + Clone>(base: &T, value: &T) -> Option<Spanned<T>> {
            (base != value).then(|| Spanned::new(0..0, value.clone()))
        }
        let (b, p) = (base, params);
        RawParams {
            antenna_to_front_m: changed(&b.antenna_to_front_m, &p.antenna_to_front_m),
            antenna_to_rear_m: changed(&b.antenna_to_rear_m, &p.antenna_to_rear_m),
            a_max_mps2: changed(&b.a_max_mps2, &p.a_max_mps2),
            d_max_mps2: changed(&b.d_max_mps2, &p.d_max_mps2),
            jerk_max_mps3: changed(&b.jerk_max_mps3, &p.jerk_max_mps3),
            headway_ego_s: changed(&b.headway_ego_s, &p.headway_ego_s),
            headway_coop_s: changed(&b.headway_coop_s, &p.headway_coop_s),
            braking_factor: changed(&b.braking_factor, &p.braking_factor),
            d_safe_m: changed(&b.d_safe_m, &p.d_safe_m),
            actuator_delay_s: changed(&b.actuator_delay_s, &p.actuator_delay_s),
            mass_kg: changed(&b.mass_kg, &p.mass_kg),
            drag_coeff_n_per_mps2: changed(&b.drag_coeff_n_per_mps2, &p.drag_coeff_n_per_mps2),
            linear_coeff_n_per_mps: changed(&b.linear_coeff_n_per_mps, &p.linear_coeff_n_per_mps),
            mechanical_drag_n: changed(&b.mechanical_drag_n, &p.mechanical_drag_n),
            gear_ratio_per_m: changed(&b.gear_ratio_per_m, &p.gear_ratio_per_m),
            emission_class: changed(&b.emission_class, &p.emission_class),
        }
    }
}

impl Checker<'_> {
    pub(super) fn params(&mut self, prefix: &str, raw: &RawParams) -> bool {
        let mut ok = true;
        for (name, value, bound) in raw.numbers() {
            ok &= self.check(&format!("{prefix}.{name}"), value, bound);
        }
        if let Some(class) = &raw.emission_class
            && let Err(e) = crate::emissions::EmissionClass::by_name(class.get_ref().trim())
        {
            let key = format!("{prefix}.emission_class");
            let message = if class.get_ref().trim().is_empty() {
                "must name an emission class, e.g. \"PC_petrol_Euro-4\"".to_string()
            } else {
                e.to_string()
            };
            self.fail(Some(class.span()), &key, message);
            ok = false;
        }
        ok
    }
}
