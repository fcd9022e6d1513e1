//! Table-driven tests of the state machine over every (state, transition) pair.

use super::graph::td;
use super::*;
use CallbackResult::*;
use State as S;
use Transition as T;

const PUBLIC: [Transition; 7] = [
    T::Configure,
    T::Cleanup,
    T::Activate,
    T::Deactivate,
    T::UnconfiguredShutdown,
    T::InactiveShutdown,
    T::ActiveShutdown,
];

fn at(state: State) -> Lifecycle {
    Lifecycle { state }
}

/// The design article's table: (start, transition) -> (transition state, end after
/// success, failure, error with on_error succeeding).
fn expected(start: State, t: Transition) -> Option<(State, State, State, State)> {
    Some(match (start, t) {
        (S::Unconfigured, T::Configure) => (
            S::Configuring,
            S::Inactive,
            S::Unconfigured,
            S::Unconfigured,
        ),
        (S::Inactive, T::Cleanup) => (S::CleaningUp, S::Unconfigured, S::Inactive, S::Unconfigured),
        (S::Inactive, T::Activate) => (S::Activating, S::Active, S::Inactive, S::Unconfigured),
        (S::Active, T::Deactivate) => (S::Deactivating, S::Inactive, S::Active, S::Unconfigured),
        (S::Unconfigured, T::UnconfiguredShutdown)
        | (S::Inactive, T::InactiveShutdown)
        | (S::Active, T::ActiveShutdown) => {
            (S::ShuttingDown, S::Finalized, S::Finalized, S::Unconfigured)
        }
        _ => return None,
    })
}

#[test]
fn every_state_and_transition_pair_by_id() {
    for start in State::ALL {
        for t in GRAPH.iter().map(|d| d.transition) {
            let mut lc = at(start);
            let r = lc.begin(TransitionRequest::Id(t.id()));
            match expected(start, t) {
                None => {
                    assert!(r.is_err(), "{start} {t}: {r:?}");
                    assert_eq!(lc.state(), start, "a refused request changes nothing");
                }
                Some((mid, ok, fail, err)) => {
                    for (outcome, end) in [(Success, ok), (Failure, fail), (Error, err)] {
                        let mut lc = at(start);
                        let p = lc.begin(TransitionRequest::Id(t.id())).unwrap();
                        assert_eq!(lc.state(), mid, "{start} {t}");
                        assert_eq!((p.transition(), p.intermediate()), (t, mid));
                        assert_eq!(p.start().state(), start);
                        assert_eq!(p.goal().state(), ok);
                        assert_eq!(*p.step(), td(t, start, mid));
                        let f = lc.finish(p, outcome);
                        assert_eq!(f.state.state(), end, "{start} {t} {outcome:?}");
                        assert_eq!(lc.state(), end);
                        assert_eq!(f.success, outcome == Success);
                        let steps: Vec<_> = f.steps.iter().collect();
                        assert_eq!(steps[0].start, mid);
                        assert_eq!(steps[0].transition.label(), outcome.label());
                        assert_eq!(steps.last().unwrap().goal, end);
                        assert_eq!(steps.len(), if outcome == Error { 2 } else { 1 });
                        if outcome == Error {
                            assert_eq!(
                                *steps[1],
                                td(T::OnErrorSuccess, S::ErrorProcessing, S::Unconfigured)
                            );
                        }
                    }
                }
            }
        }
        // Ids no state offers: create (0), destroy (8), the callback codes, garbage.
        for id in [0, 8, 9, 97, 98, 99, 255] {
            assert!(at(start).begin(TransitionRequest::Id(id)).is_err());
        }
    }
}

#[test]
fn every_state_and_label() {
    let labels = [
        "configure",
        "cleanup",
        "activate",
        "deactivate",
        "shutdown",
        "transition_success",
        "transition_failure",
        "transition_error",
        "create",
        "destroy",
        "Configure",
        "",
    ];
    for start in State::ALL {
        for label in labels {
            let want = PUBLIC
                .into_iter()
                .find(|t| t.label() == label && expected(start, *t).is_some());
            let mut lc = at(start);
            match (lc.begin(TransitionRequest::Label(label)), want) {
                (Ok(p), Some(t)) => assert_eq!(p.transition(), t, "{start} {label}"),
                (Err(_), None) => assert_eq!(lc.state(), start),
                (r, w) => panic!("{start} `{label}`: got {r:?}, want {w:?}"),
            }
        }
    }
    // `shutdown` resolves to the id of the current state's shutdown.
    for (s, id) in [(S::Unconfigured, 5), (S::Inactive, 6), (S::Active, 7)] {
        let p = at(s).begin(TransitionRequest::Label("shutdown")).unwrap();
        assert_eq!(p.transition().id(), id);
    }
}

#[test]
fn a_label_takes_precedence_over_the_id_as_in_rclcpp() {
    assert_eq!(
        TransitionRequest::from_msg(0, "configure"),
        TransitionRequest::Label("configure")
    );
    assert_eq!(TransitionRequest::from_msg(3, ""), TransitionRequest::Id(3));
    // id 3 (activate) with label configure, from unconfigured: configure.
    let p = Lifecycle::new()
        .begin(TransitionRequest::from_msg(3, "configure"))
        .unwrap();
    assert_eq!(p.transition(), T::Configure);
}

#[test]
fn on_error_decides_where_errorprocessing_leads() {
    for (on_error, end, via) in [
        (Success, S::Unconfigured, T::OnErrorSuccess),
        (Failure, S::Finalized, T::OnErrorFailure),
        (Error, S::Finalized, T::OnErrorError),
    ] {
        let mut lc = at(S::Inactive);
        let p = lc.begin(T::Activate.into()).unwrap();
        let f = lc.finish_with_on_error(p, Error, on_error);
        assert_eq!(f.state.state(), end);
        let steps: Vec<_> = f.steps.iter().map(|d| d.transition).collect();
        assert_eq!(steps, [T::OnActivateError, via]);
    }
}

#[test]
fn nothing_starts_while_a_transition_is_pending() {
    let mut lc = Lifecycle::new();
    let p = lc.begin(T::Configure.into()).unwrap();
    for label in ["configure", "transition_success", "shutdown"] {
        assert_eq!(
            lc.begin(TransitionRequest::Label(label)),
            Err(LifecycleError::InTransition {
                state: S::Configuring
            })
        );
    }
    assert_eq!(lc.primary(), None);
    assert_eq!(lc.finish(p, Success).state, PrimaryState::Inactive);
    assert_eq!(lc.primary(), Some(PrimaryState::Inactive));
}

#[test]
fn a_fault_drops_the_node_from_active_to_inactive_through_deactivate() {
    let mut lc = at(S::Active);
    let f = lc.fail_from_active().unwrap();
    assert_eq!(f.state, PrimaryState::Inactive);
    let steps: Vec<_> = f.steps.iter().copied().collect();
    assert_eq!(
        steps,
        [
            td(T::Deactivate, S::Active, S::Deactivating),
            td(T::OnDeactivateSuccess, S::Deactivating, S::Inactive)
        ]
    );
    for s in State::ALL.into_iter().filter(|s| *s != S::Active) {
        assert_eq!(
            at(s).fail_from_active(),
            Err(LifecycleError::NotActive { state: s })
        );
    }
}

#[test]
fn ids_labels_and_tables_follow_lifecycle_msgs_and_rcl() {
    let ids: Vec<u8> = State::ALL.iter().map(|s| s.id()).collect();
    assert_eq!(ids, [0, 1, 2, 3, 4, 10, 11, 12, 13, 14, 15]);
    for s in State::ALL {
        assert_eq!(State::from_id(s.id()), Some(s));
        // Each state's list is the graph's transitions from it, in graph order.
        let from: Vec<_> = GRAPH.iter().filter(|d| d.start == s).copied().collect();
        assert_eq!(s.available_transitions(), from.as_slice(), "{s}");
    }
    assert_eq!(State::from_id(5), None);
    for d in GRAPH {
        assert_eq!(Transition::from_id(d.transition.id()), Some(d.transition));
    }
    let offered = |s: State| -> Vec<(u8, &str)> {
        s.available_transitions()
            .iter()
            .map(|d| (d.transition.id(), d.transition.label()))
            .collect()
    };
    assert_eq!(
        offered(S::Unconfigured),
        [(1, "configure"), (5, "shutdown")]
    );
    assert_eq!(
        offered(S::Inactive),
        [(2, "cleanup"), (3, "activate"), (6, "shutdown")]
    );
    assert_eq!(offered(S::Active), [(4, "deactivate"), (7, "shutdown")]);
    assert_eq!(
        offered(S::Configuring),
        [
            (10, "transition_success"),
            (11, "transition_failure"),
            (12, "transition_error")
        ]
    );
    assert!(offered(S::Finalized).is_empty());
    assert!(PUBLIC.iter().all(|t| t.is_public()));
    assert!(!T::OnErrorError.is_public());
}

#[test]
fn errors_name_what_is_available() {
    let e = Lifecycle::new()
        .begin(TransitionRequest::Label("activate"))
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "no transition labelled `activate` from state unconfigured (available: configure (1), shutdown (5))"
    );
    let e = at(S::Finalized)
        .begin(TransitionRequest::Id(1))
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "transition id 1 is not available from state finalized (available: none)"
    );
}
