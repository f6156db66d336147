//! Public constructors of the crate (and of dm-reduce's options it re-exports) return errors,
//! never panic, on empty, zero and non-finite settings.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nmpc_tree::dm_reduce::{Reduce, Reducer, ReducerSettings};
use nmpc_tree::{
    ComponentSchedule, ConstantDmPlanner, DiracMixture, EkfPlanner, PdsPlanner, SearchOptions, TreeSearch,
    Vector,
};

#[test]
fn schedules_search_and_settings_refuse_bad_values() {
    assert!(ComponentSchedule::new(Vec::new()).is_err());
    assert!(ComponentSchedule::new(vec![0]).is_err());
    assert!(ComponentSchedule::new(vec![3, 1, 2]).is_err());
    assert!(TreeSearch::<f64>::new(SearchOptions::new(0)).is_err());
    assert!(EkfPlanner::new(4, 0).is_err());
    // (An infinite step limit is no limit, as `None` is: accepted.)
    for bad in [0.0, -1.0, f64::NAN, f64::NEG_INFINITY] {
        let settings = ReducerSettings { max_step: Some(bad), ..ReducerSettings::default() };
        assert!(settings.options().is_err(), "{bad}");
    }
    for bad in [0, nmpc_tree::dm_reduce::MAX_ITERATIONS + 1] {
        let settings = ReducerSettings { iterations: bad, ..ReducerSettings::default() };
        assert!(settings.options().unwrap_err().to_string().contains("iterations"), "{bad}");
    }
    for bad in [0.0, -1.0, f64::NAN] {
        let options = nmpc_tree::dm_reduce::ReducerOptions { max_step: bad, ..Default::default() };
        assert!(
            PdsPlanner::paper().with_reducer(options.clone()).unwrap_err().to_string().contains("max_step")
        );
        assert!(ConstantDmPlanner::paper().with_reducer(options).is_err(), "{bad}");
    }
}

#[test]
fn the_reducer_refuses_a_zero_count() {
    let dm = DiracMixture::uniform(vec![Vector::<2>::zeros(), Vector::<2>::new(1.0, 0.0)]).unwrap();
    let mut reducer = Reducer::<2>::default();
    assert!(reducer.reduce(&dm, 0).is_err());
}
