//! Regression tests of the DDS stack's fixes (third_party/patches), each through ros2-client's
//! public API as the nodes use it, on loopback. Each test names the patch it guards.
//! - rustdds 0001 (DATA_FRAG inline QoS): a service reply larger than one datagram arrives.
//!   On the published crate it never does (and a debug build's event loop panics).
//! - rustdds 0003 (topic cache depth): a keep-last-1 reader holds one sample, not 64. On the
//!   published crate it grew 61 MB holding 60 samples of 1 MB.
//! - rustdds 0002 (a new reader's window): a reader matching after 10,000 samples makes no
//!   publication fail or stall. In one process on loopback the published crate passes this
//!   too (the late reader acknowledges within the blocking time); the stall shows across
//!   processes and hosts (tests/cross_host.sh late_subscriber) and in the patch's unit test.
//! - rustdds 0007 (topic records of departed endpoints): a server that 12 clients came to and
//!   left knows no more topic records than before the first came. On the published crate it
//!   keeps each client's records for as long as it runs.
//! - ros2-client 0001 (the server waits for the client's reply reader): 50 new clients in a
//!   row, each sending the instant `wait_for_service` returns, all get their first reply. The
//!   deterministic check is tests/interop/run_interop.sh first_reply_late_reader.
//! - ros2-client 0005 (a wait re-checks on every event): a client whose node saw a burst of
//!   other matches while its `wait_for_service` was not being polled still finds the
//!   service. On the published crate the burst fills the wait's 8-event channel, the
//!   service's own match events are dropped, and the wait never ends.
//!
//! The DDS participants stay on 127.0.0.1 (run in a network namespace with only `lo`, as
//! tests/run_all.sh does). One test at a time: the memory test measures the whole process.

use futures::StreamExt;
use pe_hybrid_msgs::{
    trigger_service_type, Header, JointState, Time, TriggerRequest, TriggerResponse,
};
use pe_hybrid_nodes::ros::env::RosEnv;
use pe_hybrid_nodes::ros::qos;
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, ServiceMapping};
use std::time::{Duration, Instant};

/// History depth of the late-reader test (rmw's default).
const DEPTH: usize = 10;

static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

fn context(domain: u16) -> Context {
    RosEnv {
        domain_id: domain,
        localhost_only: true,
        cyclone_services: false,
        interfaces: vec![],
    }
    .context()
    .expect("DDS participant on loopback")
}

fn node(ctx: &Context, name: &str) -> Node {
    let mut n = ctx
        .new_node(
            NodeName::new("/dds_stack", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .expect("node");
    let spinner = n.spinner().expect("spinner");
    tokio::spawn(async move {
        let _ = spinner.spin().await;
    });
    n
}

fn joint_state_type() -> MessageTypeName {
    MessageTypeName::new("sensor_msgs", "JointState")
}

fn state(i: usize, len: usize) -> JointState {
    JointState {
        header: Header::at(Time::from_nanos(i as i64 * 4_000_000)),
        name: vec![format!("knee{i}")],
        position: vec![i as f64; len],
        velocity: vec![],
        effort: vec![],
    }
}

/// A `std_srvs/Trigger` server on `name` answering every request with `message`.
fn serve_trigger(n: &mut Node, name: &Name, message: String) {
    let server = n
        .create_server::<TriggerRequest, TriggerResponse>(
            ServiceMapping::Enhanced,
            name,
            &trigger_service_type(),
            qos::services(),
            qos::services(),
        )
        .unwrap();
    tokio::spawn(async move {
        while let Ok((id, _)) = server.async_receive_request().await {
            let r = TriggerResponse {
                success: true,
                message: message.clone(),
            };
            let _ = server.async_send_response(id, r).await;
        }
    });
}

/// A `std_srvs/Trigger` client of `name`.
fn trigger_client(
    n: &mut Node,
    name: &Name,
) -> ros2_client::Client<TriggerRequest, TriggerResponse> {
    n.create_client::<TriggerRequest, TriggerResponse>(
        ServiceMapping::Enhanced,
        name,
        &trigger_service_type(),
        qos::services(),
        qos::services(),
    )
    .unwrap()
}

/// A participant serving `std_srvs/Trigger` on `/dds_stack/NAME`, answering `message`
/// (the participant and node are returned: dropping them ends the server).
fn trigger_server(domain: u16, name: &str, message: String) -> (Context, Node, Name) {
    let ctx = context(domain);
    let mut server_node = node(&ctx, "server");
    let name = Name::new("/dds_stack", name).unwrap();
    serve_trigger(&mut server_node, &name, message);
    (ctx, server_node, name)
}

/// A new participant with a `std_srvs/Trigger` client of `name` that has discovered the
/// service (the participant and node are returned: dropping them ends the client).
async fn new_trigger_client(
    domain: u16,
    i: usize,
    name: &Name,
) -> (
    Context,
    Node,
    ros2_client::Client<TriggerRequest, TriggerResponse>,
) {
    let cctx = context(domain);
    let mut cn = node(&cctx, &format!("client{i}"));
    let client = trigger_client(&mut cn, name);
    tokio::time::timeout(Duration::from_secs(30), client.wait_for_service(&cn))
        .await
        .unwrap_or_else(|_| panic!("client {i}: the service was not discovered"));
    (cctx, cn, client)
}

/// Up to `tries` requests, each given `wait` for its reply: the first reply.
async fn call_trigger(
    client: &ros2_client::Client<TriggerRequest, TriggerResponse>,
    tries: usize,
    wait: Duration,
) -> Option<TriggerResponse> {
    for _ in 0..tries {
        let id = client
            .async_send_request(TriggerRequest::default())
            .await
            .unwrap();
        if let Ok(Ok(r)) = tokio::time::timeout(wait, client.async_receive_response(id)).await {
            return Some(r);
        }
    }
    None
}

fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).map(|v| v.parse().unwrap_or(0)))
        })
        .unwrap_or(0)
}

/// rustdds 0001: a reply of 200 KB, three loopback datagrams, reaches the client.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
async fn a_service_reply_larger_than_a_datagram_arrives() {
    let _one = ONE_AT_A_TIME.lock().await;
    let big = "x".repeat(200_000);
    let (_ctx, _server_node, name) = trigger_server(81, "big_reply", big.clone());
    let (_cctx, _cn, client) = new_trigger_client(81, 0, &name).await;
    // Resent on silence, so only a reply that can never arrive fails the test.
    let got = call_trigger(&client, 5, Duration::from_secs(3)).await;
    let r = got.expect("a 200 KB reply within 5 requests (a fragmented reply was malformed)");
    assert!(r.success);
    assert_eq!(r.message.len(), big.len());
}

/// rustdds 0002: a reliable writer with more than 8192 samples behind it keeps publishing
/// when a new reader matches.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
async fn a_reader_matching_after_8192_samples_stalls_no_publication() {
    let _one = ONE_AT_A_TIME.lock().await;
    let ctx = context(82);
    let mut pub_node = node(&ctx, "streamer");
    let name = Name::new("/dds_stack", "stream").unwrap();
    let topic = pub_node
        .create_topic(&name, joint_state_type(), &qos::reliable(DEPTH))
        .unwrap();
    let publisher = pub_node
        .create_publisher::<JointState>(&topic, Some(qos::reliable(DEPTH)))
        .unwrap();
    // A first reader that keeps up, in a participant of its own.
    let rctx = context(82);
    let mut first = node(&rctx, "first");
    let rtopic = first
        .create_topic(&name, joint_state_type(), &qos::reliable(DEPTH))
        .unwrap();
    let sub = first
        .create_subscription::<JointState>(&rtopic, Some(qos::reliable(DEPTH)))
        .unwrap();
    let received = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let r2 = received.clone();
    tokio::spawn(async move {
        let mut s = Box::pin(sub.async_stream());
        while let Some(x) = s.next().await {
            if x.is_ok() {
                r2.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        }
    });
    tokio::time::sleep(Duration::from_secs(2)).await;
    // 10,000 samples over about 7 s, as a stream does (the writer's periodic cache cleaning
    // runs in between); retried while the window is full: only the count matters here.
    let mut sent = 0;
    while sent < 10_000 {
        if publisher.publish(state(sent, 1)).is_ok() {
            sent += 1;
        }
        if sent % 3 == 0 {
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    let t = Instant::now();
    while received.load(std::sync::atomic::Ordering::Relaxed) < 10_000 && t.elapsed().as_secs() < 20
    {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(received.load(std::sync::atomic::Ordering::Relaxed) >= 9000);
    // Everything acknowledged; then stream at 1 kHz for 4 s, a new reader joining after 1 s.
    tokio::time::sleep(Duration::from_secs(1)).await;
    let mut failures = 0;
    let mut slowest = Duration::ZERO;
    let mut late = None;
    let start = Instant::now();
    let mut i = sent;
    while start.elapsed() < Duration::from_secs(4) {
        if late.is_none() && start.elapsed() > Duration::from_secs(1) {
            let lctx = context(82);
            let mut ln = node(&lctx, "late");
            let lt = ln
                .create_topic(&name, joint_state_type(), &qos::reliable(DEPTH))
                .unwrap();
            let ls = ln
                .create_subscription::<JointState>(&lt, Some(qos::reliable(DEPTH)))
                .unwrap();
            late = Some((lctx, ln, ls));
        }
        let t_pub = Instant::now();
        if publisher.publish(state(i, 1)).is_err() {
            failures += 1;
        }
        let took = t_pub.elapsed();
        if took > slowest {
            slowest = took;
        }
        i += 1;
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    let (_c, _n, ls) = late.unwrap();
    let mut late_got = 0;
    while let Ok(Some(_)) = ls.take() {
        late_got += 1;
    }
    eprintln!(
        "late reader: {late_got} samples; {failures} refused; slowest publication {slowest:?}"
    );
    assert!(late_got > 0, "the late reader received nothing");
    assert_eq!(
        failures, 0,
        "{failures} publications refused after a reader matched late (late reader got {late_got})"
    );
}

/// rustdds 0003, the reader's side (a child process, so that only its memory is measured): a
/// keep-last-1 reader that does not take keeps one 1 MB sample, not 64.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
async fn a_keep_last_1_reader_holds_one_sample() {
    if std::env::var("PE_DDS_STACK_CHILD").is_ok() {
        return keep_last_1_reader_child().await;
    }
    let _one = ONE_AT_A_TIME.lock().await;
    use std::io::{BufRead, Write};
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "a_keep_last_1_reader_holds_one_sample",
            "--nocapture",
            "--include-ignored",
        ])
        .env("PE_DDS_STACK_CHILD", "1")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Whatever happens, the child is gone after 3 minutes (a read below never blocks longer).
    let pid = child.id() as libc::pid_t;
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs(180));
        // SAFETY: kill(2) on the child's pid; harmless if it has already exited.
        unsafe { libc::kill(pid, libc::SIGKILL) };
    });
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    // (libtest may print "test NAME ... " on the same line before the child's own output)
    while !line.contains("ready") {
        line.clear();
        assert!(out.read_line(&mut line).unwrap() > 0, "child ended early");
    }
    let ctx = context(83);
    let mut n = node(&ctx, "big_writer");
    let name = Name::new("/dds_stack", "big").unwrap();
    let q = qos::reliable(1);
    let topic = n.create_topic(&name, joint_state_type(), &q).unwrap();
    let publisher = n.create_publisher::<JointState>(&topic, Some(q)).unwrap();
    tokio::time::sleep(Duration::from_secs(2)).await; // matched
    for i in 0..60 {
        // 1 MB each; resent while the window is full.
        for _ in 0..100 {
            if publisher.publish(state(i, 131_072)).is_ok() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    tokio::time::sleep(Duration::from_secs(2)).await; // all delivered
    let mut stdin = child.stdin.take().unwrap();
    writeln!(stdin, "done").unwrap();
    let mut growth = None;
    let mut latest = None;
    loop {
        line.clear();
        if out.read_line(&mut line).unwrap() == 0 {
            break;
        }
        if let Some((_, v)) = line.trim().split_once("rss_growth_kb=") {
            growth = v.parse::<i64>().ok();
        }
        if let Some((_, v)) = line.trim().split_once("latest=") {
            latest = v.parse::<i64>().ok();
        }
    }
    assert!(child.wait().unwrap().success());
    let growth = growth.expect("the child reported its memory");
    assert_eq!(latest, Some(59), "the reader's one sample is the latest");
    assert!(
        growth < 16 * 1024,
        "a keep-last-1 reader grew {growth} kB holding 60 samples of 1 MB"
    );
}

async fn keep_last_1_reader_child() {
    let ctx = context(83);
    let mut n = node(&ctx, "big_reader");
    let name = Name::new("/dds_stack", "big").unwrap();
    let q = qos::reliable(1);
    let topic = n.create_topic(&name, joint_state_type(), &q).unwrap();
    let sub = n
        .create_subscription::<JointState>(&topic, Some(q))
        .unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let before = rss_kb();
    println!("ready");
    let mut line = String::new();
    tokio::task::spawn_blocking(move || std::io::stdin().read_line(&mut line))
        .await
        .unwrap()
        .unwrap();
    let growth = rss_kb() as i64 - before as i64;
    println!("rss_growth_kb={growth}");
    let mut latest = -1;
    while let Ok(Some((m, _))) = sub.take() {
        latest = m.position[0] as i64;
    }
    println!("latest={latest}");
}

/// ros2-client 0001: each new client's first request, sent the instant the service is
/// discovered, is answered.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
async fn fifty_new_clients_each_get_their_first_reply() {
    let _one = ONE_AT_A_TIME.lock().await;
    let (_ctx, _server_node, name) = trigger_server(84, "first_reply", "ok".into());
    let mut lost = vec![];
    for i in 0..50 {
        let (_cctx, _cn, client) = new_trigger_client(84, i, &name).await;
        match call_trigger(&client, 1, Duration::from_secs(5)).await {
            Some(r) if r.success => {}
            _ => lost.push(i),
        }
    }
    assert!(lost.is_empty(), "first requests never answered: {lost:?}");
}

/// rustdds 0007: the topic records of clients that came and went are forgotten.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
async fn clients_that_leave_leave_no_topic_records() {
    let _one = ONE_AT_A_TIME.lock().await;
    let (ctx, _server_node, name) = trigger_server(85, "records", "ok".into());
    tokio::time::sleep(Duration::from_millis(500)).await;
    let before = ctx.discovered_topics_raw().len();
    for i in 0..12 {
        {
            let (_cctx, _cn, client) = new_trigger_client(85, i, &name).await;
            let reply = call_trigger(&client, 5, Duration::from_secs(3)).await;
            assert!(reply.is_some(), "client {i} got no reply");
            let with_client = ctx.discovered_topics_raw().len();
            assert!(
                with_client > before,
                "the server knows no topic record of client {i} ({with_client}, {before} before)"
            );
        } // the client's participant disposes of itself
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let now = ctx.discovered_topics_raw().len();
            if now <= before {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "10 s after client {i} left, the server still knows {now} topic records ({before} before any client came)"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

/// ros2-client 0005: `wait_for_service` ends once the service is matched, even when the
/// events telling it so were dropped because a burst of other matches filled its channel.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
async fn a_wait_for_service_survives_a_burst_of_other_matches() {
    let _one = ONE_AT_A_TIME.lock().await;
    let topics: Vec<Name> = (0..12)
        .map(|i| Name::new("/dds_stack", &format!("burst{i}")).unwrap())
        .collect();
    let cctx = context(86);
    let mut cn = node(&cctx, "waiter");
    // Readers that the burst's writers will match.
    let mut subs = vec![];
    for name in &topics {
        let t = cn
            .create_topic(name, joint_state_type(), &qos::reliable(DEPTH))
            .unwrap();
        subs.push(
            cn.create_subscription::<JointState>(&t, Some(qos::reliable(DEPTH)))
                .unwrap(),
        );
    }
    // The other participant, discovered before the wait starts (so that the matches of its
    // node's own endpoints are not among the wait's events).
    let sctx = context(86);
    let mut sn = node(&sctx, "burster");
    tokio::time::sleep(Duration::from_secs(2)).await;
    let name = Name::new("/dds_stack", "burst_service").unwrap();
    let client = trigger_client(&mut cn, &name);
    let mut wait = Box::pin(client.wait_for_service(&cn));
    // The first poll registers the wait's event channels; then it is left unpolled, as a
    // task on a busy executor is.
    assert!(futures::FutureExt::now_or_never(&mut wait).is_none());
    // The burst: 12 writers matched by the waiting node's readers.
    let mut pubs = vec![];
    for name in &topics {
        let t = sn
            .create_topic(name, joint_state_type(), &qos::reliable(DEPTH))
            .unwrap();
        pubs.push(
            sn.create_publisher::<JointState>(&t, Some(qos::reliable(DEPTH)))
                .unwrap(),
        );
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    while subs.iter().any(|s| s.get_publisher_count(&cn) == 0) {
        assert!(
            Instant::now() < deadline,
            "the burst's writers were not matched in 20 s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    serve_trigger(&mut sn, &name, "ok".into());
    // Let the service's endpoints match (their events now find the channels full).
    tokio::time::sleep(Duration::from_secs(3)).await;
    tokio::time::timeout(Duration::from_secs(20), wait)
        .await
        .expect("wait_for_service never ended although the service was matched");
    let reply = call_trigger(&client, 5, Duration::from_secs(3)).await;
    assert!(
        reply.is_some_and(|r| r.success),
        "no reply after the wait ended"
    );
}
