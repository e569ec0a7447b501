//! The reference flown on its own: the partition on the noise-free plant through the harness's
//! loop (the loop the recording runs, with nothing else in it).

use anyhow::{Result, bail};
use harness::run::PlantLoop;
use interfaces::msgs::Phase;
use interfaces::scenario::Scenario;
use interfaces::wire::EndReason;

/// Time of the PDI on the noise-free reference \[s\] (the partition on the noise-free plant).
pub fn reference_pdi_time(s: &Scenario) -> Result<f64> {
    Ok(fly_reference(s, true)?.t_pdi_s)
}

/// The noise-free reference flown by the partition alone, without any covariance work.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceFlight {
    /// Frames flown.
    pub frames: u64,
    /// PDI time \[s\].
    pub t_pdi_s: f64,
    /// Contact time \[s\] (the frame at whose end the vehicle is at or below the site's height,
    /// as the recording ends the run); `None` when the flight stopped at PDI.
    pub t_contact_s: Option<f64>,
}

/// Flies the partition on the noise-free plant, the loop the LinCov recording runs (the same
/// harness: configuration, initial estimate and contact rule) with nothing else in it: what the
/// recording's reference flight costs on its own (`lander bench --lincov`).
pub fn reference_flight(s: &Scenario) -> Result<ReferenceFlight> {
    fly_reference(s, false)
}

fn fly_reference(s: &Scenario, stop_at_pdi: bool) -> Result<ReferenceFlight> {
    let mut fsw = harness::flight_software(s)?;
    let mut plant = PlantLoop::noise_free(s);
    let mut t_pdi_s = None;
    let mut frames = 0;
    while let Some((sf, truth)) = plant.next_frame() {
        frames += 1;
        let out = fsw.step(&sf);
        let t_s = sf.time.as_secs_f64();
        if out.telemetry.phase != Phase::Coast {
            let t_pdi = *t_pdi_s.get_or_insert(t_s);
            if stop_at_pdi {
                return Ok(ReferenceFlight { frames, t_pdi_s: t_pdi, t_contact_s: None });
            }
        }
        match (plant.apply(&truth, &out.cmd, &out.telemetry), t_pdi_s) {
            (Some(EndReason::Touchdown), Some(t_pdi)) => {
                return Ok(ReferenceFlight { frames, t_pdi_s: t_pdi, t_contact_s: Some(t_s) });
            }
            (Some(EndReason::NonFinite), _) => bail!("the reference became non-finite at t = {t_s} s"),
            _ => {}
        }
    }
    match t_pdi_s {
        None => bail!("the reference never reached PDI"),
        Some(_) => bail!("the reference never reached the surface"),
    }
}
