mod common;
use handsim_plant::spec::RollingForm;
use handsim_plant::*;
#[test]
fn scratch() {
    for g in [9.81, 0.0] {
        let (m, i) = common::paper000(g, RollingForm::Exact);
        let model = Model::new(&m).unwrap();
        let solver = SolverSpec {
            integrator: IntegratorSpec::Adaptive {
                relative_tolerance: 1e-11,
                absolute_tolerance: 1e-13,
            },
            stabilization: Stabilization::Projection,
        };
        let mut p = Plant::new(model, solver, &i).unwrap();
        let e0 = p.report().energy.total_j;
        let mut maxres = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..2000 {
            let r = p.step(1_000_000, &[0.0; 8]).unwrap();
            if !r.events.is_empty() {
                println!("{k} {:?}", r.events);
            }
            maxres.0 = maxres.0.max(r.residuals.position_max_m);
            maxres.1 = maxres.1.max(r.residuals.velocity_max_m_per_s);
            maxres.2 = maxres.2.max(r.residuals.no_slip_max_m_per_s);
            if k % 500 == 0 {
                println!(
                    "{k} E {:.15e} rel {:.3e} obj {:?}",
                    r.energy.total_j,
                    (r.energy.total_j - e0) / e0,
                    r.object.unwrap().position_m
                );
            }
        }
        let r = p.report();
        println!(
            "g={g} E {:.15} rel {:.3e}, res {:?}",
            r.energy.total_j,
            (r.energy.total_j - e0) / e0,
            maxres
        );
    }
}
