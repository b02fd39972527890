//! Config parser and validation, TOML bytes in: any input either parses
//! into a valid system (then the LQG, the reduction and the policies are
//! built from it) or is refused with an error; nothing panics.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match voi::config::parse_config(text) {
        Ok(voi::config::Config::System(sys)) => {
            // Keep the work per input small: the horizon is the user's.
            if sys.horizon() > 400 || sys.n() > 6 {
                return;
            }
            if let Ok(ncs) = voi::NcsProblem::new(&sys) {
                let _ = voi::policy::Voip::new(&ncs.trigger, 0.5);
                let _ = voi::policy::Aoi::new(&ncs.trigger, 0.5);
                let _ = ncs.stationary_weight();
            }
        }
        Ok(voi::config::Config::Trigger(tp)) => {
            let _ = voi::policy::Voip::new(&tp, 0.5);
        }
        Err(e) => {
            // Every refusal has a message.
            assert!(!e.to_string().is_empty());
        }
    }
});
