"""Overload with real chunk builds (issue #6): 4x the sustainable cold rate, open loop, from a C client.

1. Start the real server (loadtest.harness.start_server: 2 pool workers, default queue_limit, 1 GiB cache).
2. Peak: closed loop over distinct cold surface chunks (cy=0, fresh world) with coldget
   (benchmarks/coldget.c, run by benchmarks/cclient.py) on enough connections to keep every pool slot busy -> chunks/s.
3. Overload: ``overget`` (C, below, compiled with cc) sends FACTOR x peak requests/s on a fixed
   schedule, each a distinct cold chunk, on up to --max-conn keep-alive connections, and probes
   /healthz every 20 ms on a connection of its own; latencies count from the scheduled send time.
4. RSS of server + workers is sampled throughout; the four criteria of the issue are checked.

The Python open-loop generator (loadtest.harness.open_loop) tops out near the sustainable rate on
this 2-core machine, so it never overloaded the server; overget costs ~30 us of CPU per response.

    .venv/bin/python benchmarks/bench_overload.py            # ~40 s; writes overload-results.{md,json}
    .venv/bin/python benchmarks/bench_overload.py --nginx --sources 200   # the overload through the
        # deployment's nginx (docker/nginx.conf, real nginx on loopback), from 200 client addresses
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import psutil

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from loadtest.harness import ServerProcess, distinct_paths, drained, pct, start_server  # noqa: E402
from loadtest.proxy import RunningNginx, start_nginx  # noqa: E402

MiB = 1024 * 1024
SHED = (503, 429)  # refusals: the service's 503s, and with --nginx also nginx's 503s and 429s
OVERHEAD_MIB = 64  # loadtest/README.md "Memory"
CC = shutil.which("cc") or shutil.which("gcc")

# The open-loop client. One epoll loop: due sends go out on an idle keep-alive connection (a new one
# is connected while fewer than MAXCONN are open; else the send is skipped and counted), bodies are
# discarded in the kernel (MSG_TRUNC, as coldget does), and one line per answer goes to OUTFILE.
OVERGET_C = r"""/* overget: open-loop HTTP/1.1 GETs at a fixed rate, plus a /healthz probe.
 *
 * Usage: overget HOST PORT RATE SECONDS MAXCONN PATHFILE HEALTH_MS OUTFILE
 *
 * Request i is due at t0 + i/RATE (i < RATE*SECONDS), path i of PATHFILE. OUTFILE gets one line per
 * outcome, times in ms: "R status sched_ms latency_ms retry_after" (retry_after -1 when absent),
 * "E sched_ms latency_ms" (transport error: reset/closed mid-request or connect failed),
 * "H status sched_ms latency_ms" (health probe, due every HEALTH_MS on its own connection; a probe
 * due while the previous one is still out is not sent, its latency shows in the one still out).
 * stdout: "sent N skipped K late L opened C unfinished U seconds S" (late: sent > 5 ms after due;
 * unfinished: no answer 30 s after the last send).
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#define BUF (16 * 1024)
#define DISCARD (1 << 30)

struct conn {
    int fd, busy, idle_pos, health;
    double sched;
    char buf[BUF];
    size_t have;
    long long remain; /* body bytes to come; -1 while reading the head */
    int status, keep;
    double retry;
};

static struct sockaddr_in addr;
static int nsources;
static const char *host;
static struct conn **idle;
static int nidle, nopen, ep;
static double t0;
static FILE *out;
static long long opened, inflight;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec / 1e9;
}

static struct conn *connect_one(int health) {
    struct conn *c = calloc(1, sizeof *c);
    c->fd = socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    setsockopt(c->fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    /* OVERGET_SOURCES=N: connections come from 127.0.0.2 .. 127.0.0.(N+1) in turn, as from N
     * clients (a proxy's per-address limits then see many clients, not one) */
    if (c->fd >= 0 && nsources > 0 && !health) {
        struct sockaddr_in src = {.sin_family = AF_INET};
        src.sin_addr.s_addr = htonl(0x7f000002u + (unsigned)(opened % nsources));
        bind(c->fd, (struct sockaddr *)&src, sizeof src);
    }
    /* loopback: a blocking connect returns once the kernel has the handshake, i.e. at once */
    if (c->fd < 0 || connect(c->fd, (struct sockaddr *)&addr, sizeof addr) != 0) {
        if (c->fd >= 0) close(c->fd);
        free(c);
        return NULL;
    }
    fcntl(c->fd, F_SETFL, O_NONBLOCK);
    c->remain = -1;
    c->idle_pos = -1;
    c->health = health;
    struct epoll_event ev = {.events = EPOLLIN | EPOLLRDHUP, .data.ptr = c};
    epoll_ctl(ep, EPOLL_CTL_ADD, c->fd, &ev);
    opened++;
    if (!health) nopen++;
    return c;
}

static void unidle(struct conn *c) {
    if (c->idle_pos < 0) return;
    idle[c->idle_pos] = idle[--nidle];
    idle[c->idle_pos]->idle_pos = c->idle_pos;
    c->idle_pos = -1;
}

static void drop(struct conn *c) {
    unidle(c);
    epoll_ctl(ep, EPOLL_CTL_DEL, c->fd, NULL);
    close(c->fd);
    if (c->busy && !c->health) {
        fprintf(out, "E %.3f %.3f\n", (c->sched - t0) * 1e3, (now() - c->sched) * 1e3);
        inflight--;
    }
    if (!c->health) nopen--;
    free(c);
}

static int send_get(struct conn *c, const char *path, double sched) {
    char req[4096];
    int n = snprintf(req, sizeof req, "GET %s HTTP/1.1\r\nHost: %s\r\n\r\n", path, host);
    c->busy = 1;
    c->sched = sched;
    c->have = 0;
    c->remain = -1;
    if (!c->health) inflight++;
    /* a request is small: the socket buffer takes it whole, or the connection is broken */
    return write(c->fd, req, (size_t)n) == n ? 0 : -1;
}

static void parse_head(struct conn *c, char *eoh) {
    c->status = c->have >= 12 ? atoi(c->buf + 9) : 0;
    c->remain = 0;
    c->retry = -1;
    c->keep = 1;
    for (char *p = c->buf; p < eoh; p++) {
        if (*p != '\n') continue;
        if (strncasecmp(p + 1, "content-length:", 15) == 0) c->remain = atoll(p + 16);
        else if (strncasecmp(p + 1, "retry-after:", 12) == 0) c->retry = atof(p + 13);
        else if (strncasecmp(p + 1, "connection:", 11) == 0) {
            char *v = p + 12;
            while (*v == ' ') v++;
            if (strncasecmp(v, "close", 5) == 0) c->keep = 0;
        }
    }
}

int main(int argc, char **argv) {
    if (argc != 9) {
        fprintf(stderr, "usage: overget HOST PORT RATE SECONDS MAXCONN PATHFILE HEALTH_MS OUTFILE\n");
        return 2;
    }
    host = argv[1];
    double rate = atof(argv[3]), seconds = atof(argv[4]), health_s = atof(argv[7]) / 1e3;
    int maxconn = atoi(argv[5]);
    addr.sin_family = AF_INET;
    addr.sin_port = htons((unsigned short)atoi(argv[2]));
    if (getenv("OVERGET_SOURCES")) nsources = atoi(getenv("OVERGET_SOURCES"));
    if (inet_pton(AF_INET, host, &addr.sin_addr) != 1) { fprintf(stderr, "overget: HOST must be IPv4\n"); return 2; }
    long long total = (long long)(rate * seconds);
    FILE *f = fopen(argv[6], "r");
    if (!f) { perror("overget: paths"); return 2; }
    char **paths = malloc((size_t)(total + 1) * sizeof *paths);
    char line[4096];
    long long np = 0;
    while (np < total && fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        if (*line) paths[np++] = strdup(line);
    }
    fclose(f);
    if (np < total) { fprintf(stderr, "overget: %lld paths for %lld requests\n", np, total); return 2; }
    out = fopen(argv[8], "w");
    if (!out) { perror("overget: out"); return 2; }
    static char obuf[1 << 20];
    setvbuf(out, obuf, _IOFBF, sizeof obuf);
    ep = epoll_create1(0);
    idle = calloc((size_t)maxconn + 1, sizeof *idle);
    struct conn *hc = connect_one(1);
    if (!hc) { perror("overget: connect"); return 1; }

    long long i = 0, skipped = 0, late = 0, sent = 0;
    t0 = now();
    double next_health = t0, end = t0 + seconds, give_up = end + 30;
    struct epoll_event evs[256];
    for (;;) {
        double t = now();
        for (; i < total && t0 + i / rate <= t; i++) {
            double sched = t0 + i / rate;
            struct conn *c = NULL;
            if (nidle) { c = idle[nidle - 1]; unidle(c); }
            else if (nopen < maxconn) {
                c = connect_one(0);
                if (!c) { fprintf(out, "E %.3f %.3f\n", (sched - t0) * 1e3, (now() - sched) * 1e3); continue; }
            } else { skipped++; continue; }
            if (now() - sched > 0.005) late++;
            sent++;
            if (send_get(c, paths[i], sched)) drop(c);
        }
        if (t < end && t >= next_health) {
            if (hc && !hc->busy && send_get(hc, "/healthz", next_health)) { drop(hc); hc = NULL; }
            if (!hc) { hc = connect_one(1); if (hc) next_health = t; }
            while (next_health <= t) next_health += health_s;
        }
        if (i >= total && inflight == 0) break;
        if (t > give_up) break;
        double wake = i < total ? t0 + i / rate : t + 0.1;
        if (t < end && next_health < wake) wake = next_health;
        /* round up: a 0 ms wait for a send due in 0.3 ms would spin a core away from the server */
        double left = wake - now();
        int ms = left > 0 ? (int)(left * 1e3) + 1 : 0;
        int n = epoll_wait(ep, evs, 256, ms);
        if (n < 0 && errno == EINTR) continue;
        for (int k = 0; k < n; k++) {
            struct conn *c = evs[k].data.ptr;
            for (;;) {
                ssize_t r;
                if (c->remain < 0)
                    r = recv(c->fd, c->buf + c->have, BUF - c->have, MSG_DONTWAIT);
                else
                    r = recv(c->fd, NULL, c->remain < DISCARD ? (size_t)c->remain : DISCARD, MSG_TRUNC | MSG_DONTWAIT);
                if (r < 0 && (errno == EAGAIN || errno == EINTR)) break;
                if (r <= 0 || !c->busy) { /* closed (idle keep-alive timeout) or reset, or bytes unasked for */
                    if (c == hc) hc = NULL;
                    drop(c);
                    break;
                }
                size_t got = (size_t)r, used = 0;
                if (c->remain < 0) {
                    c->have += got;
                    char *eoh = memmem(c->buf, c->have, "\r\n\r\n", 4);
                    if (!eoh) {
                        if (c->have == BUF) { if (c == hc) hc = NULL; drop(c); break; }
                        continue;
                    }
                    parse_head(c, eoh);
                    used = (size_t)(eoh - c->buf) + 4;
                    got = c->have;
                }
                long long body = (long long)(got - used);
                c->remain -= body < c->remain ? body : c->remain;
                if (c->remain == 0) {
                    double lat = (now() - c->sched) * 1e3, at = (c->sched - t0) * 1e3;
                    c->busy = 0;
                    c->remain = -1;
                    c->have = 0;
                    if (c->health) fprintf(out, "H %d %.3f %.3f\n", c->status, at, lat);
                    else {
                        fprintf(out, "R %d %.3f %.3f %g\n", c->status, at, lat, c->retry);
                        inflight--;
                    }
                    if (!c->keep) { if (c == hc) hc = NULL; drop(c); break; }
                    if (!c->health) { c->idle_pos = nidle; idle[nidle++] = c; }
                }
            }
        }
    }
    fclose(out);
    printf("sent %lld skipped %lld late %lld opened %lld unfinished %lld seconds %.6f\n", sent, skipped, late,
           opened, inflight, now() - t0);
    return 0;
}
"""


def build_overget(directory: Path) -> str:
    """Compile overget into ``directory``; raises without a C compiler."""
    if not CC:
        raise RuntimeError("no C compiler (cc/gcc) on PATH: overget cannot be built")
    src, exe = directory / "overget.c", directory / "overget"
    src.write_text(OVERGET_C)
    subprocess.run([CC, "-O2", "-Wall", "-o", str(exe), str(src)], check=True)
    return str(exe)


def raise_nofile(want: int = 20000) -> int:
    """Lift RLIMIT_NOFILE towards ``want`` (children inherit it: the client's connections, the
    server's accepted sockets); returns the soft limit now in force."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = want if hard == resource.RLIM_INFINITY else min(want, hard)
    if soft < target:
        resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
    return resource.getrlimit(resource.RLIMIT_NOFILE)[0]


def run_overget(
    exe: str,
    port: int,
    paths: list[str],
    rate: float,
    seconds: float,
    max_conn: int,
    health_ms: float = 20.0,
    sources: int = 0,
) -> dict[str, Any]:
    """Run overget once; returns its counters and the parsed per-answer records."""
    with tempfile.TemporaryDirectory() as tmp:
        plist, outf = Path(tmp) / "paths", Path(tmp) / "out"
        plist.write_text("\n".join(paths) + "\n")
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        args = [exe, "127.0.0.1", str(port), f"{rate:.3f}", f"{seconds:.3f}", str(max_conn), str(plist)]
        env = {**os.environ, "OVERGET_SOURCES": str(sources)}
        proc = subprocess.run(
            [*args, str(health_ms), str(outf)], capture_output=True, text=True, timeout=seconds + 90, env=env
        )
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode:
            raise RuntimeError(f"overget failed ({proc.returncode}): {proc.stderr.strip()}")
        f = proc.stdout.split()
        counters = {f[k]: float(f[k + 1]) for k in range(0, len(f), 2)}
        reqs: list[tuple[int, float, float, float]] = []
        errors: list[tuple[float, float]] = []
        health: list[tuple[int, float, float]] = []
        for line in outf.read_text().splitlines():
            p = line.split()
            if p[0] == "R":
                reqs.append((int(p[1]), float(p[2]), float(p[3]), float(p[4])))
            elif p[0] == "E":
                errors.append((float(p[1]), float(p[2])))
            elif p[0] == "H":
                health.append((int(p[1]), float(p[2]), float(p[3])))
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return {"counters": counters, "requests": reqs, "errors": errors, "health": health, "client_cpu_s": cpu}


def summarise(run: dict[str, Any], rate: float, seconds: float) -> dict[str, Any]:
    """Per-status counts and latency percentiles, Retry-After values, served 200s per second."""
    reqs, c = run["requests"], run["counters"]
    by_status: dict[str, dict[str, Any]] = {}
    for status in sorted({r[0] for r in reqs}):
        lat = [r[2] for r in reqs if r[0] == status]
        by_status[str(status)] = {"count": len(lat), "p50_ms": pct(lat, 0.5), "p99_ms": pct(lat, 0.99)}
    err_lat = [e[1] for e in run["errors"]]
    by_status["transport_error"] = {"count": len(err_lat), "p50_ms": pct(err_lat, 0.5), "p99_ms": pct(err_lat, 0.99)}
    retry: dict[str, int] = {}
    for r in reqs:
        if r[0] in SHED:
            key = "absent" if r[3] < 0 else f"{r[3]:g}"
            retry[key] = retry.get(key, 0) + 1
    retry = dict(sorted(retry.items(), key=lambda kv: float("inf") if kv[0] == "absent" else float(kv[0])))
    # served per second by completion time; the rate criterion counts 200s completed while the load was on
    per_s = [0] * (int(seconds) + 1)
    shed_per_s = [0] * (int(seconds) + 1)
    in_window = 0
    for r in reqs:
        if r[0] in SHED and (r[1] + r[2]) / 1000 < seconds:
            shed_per_s[int((r[1] + r[2]) / 1000)] += 1
        if r[0] == 200:
            done_s = (r[1] + r[2]) / 1000
            if done_s < seconds:
                in_window += 1
                per_s[int(done_s)] += 1
    health = run["health"]
    h_lat = [h[2] for h in health]
    return {
        "rate_asked": rate,
        "seconds": seconds,
        "scheduled": int(rate * seconds),
        "sent": int(c["sent"]),
        "skipped_no_connection": int(c["skipped"]),
        "late_over_5ms": int(c["late"]),
        "offered_per_s": c["sent"] / seconds,
        "connections_opened": int(c["opened"]),
        "unfinished": int(c["unfinished"]),
        "client_cpu_s": run["client_cpu_s"],
        "client_wall_s": c["seconds"],
        "by_status": by_status,
        "retry_after": retry,
        "served_in_window": in_window,
        "served_per_s": in_window / seconds,
        "served_each_second": per_s[: int(seconds)],
        "shed_each_second": shed_per_s[: int(seconds)],
        "healthz_probes": len(health),
        "healthz_non200": sum(1 for h in health if h[0] != 200),
        "healthz_p50_ms": pct(h_lat, 0.5),
        "healthz_p99_ms": pct(h_lat, 0.99),
        "healthz_max_ms": max(h_lat) if h_lat else None,
    }


def peak_rate(coldget_exe: str, url: str, seconds: float, connections: int, rounds: int) -> dict[str, Any]:
    """Closed-loop cold rate over distinct surface chunks of fresh worlds (coldget): best of ``rounds``."""
    import cclient

    runs = []
    for k in range(rounds):
        paths = distinct_paths(int(seconds * 6000) + 1000, f"peak{k}-")
        runs.append(cclient.run(coldget_exe, url, paths, seconds=seconds, connections=connections))
    best = max(runs, key=lambda r: r["req_per_s"])
    return {"chunks_per_s": best["req_per_s"], "rounds": runs, "connections": connections, "seconds": seconds}


def cpu_split(srv: ServerProcess) -> tuple[float, float, float]:
    """CPU seconds so far: the server process (user + system), its system part, its pool workers."""
    p = psutil.Process(srv.proc.pid)
    t = p.cpu_times()
    workers = 0.0
    for q in p.children(recursive=True):
        with contextlib.suppress(psutil.Error):
            qt = q.cpu_times()
            workers += qt.user + qt.system
    return t.user + t.system, t.system, workers


def machine_cpu() -> dict[str, float]:
    """Machine-wide CPU seconds so far by kind, from /proc/stat: softirq time (on loopback, TCP
    receive processing often runs there, charged to no process), idle and steal."""
    with open("/proc/stat") as f:
        fields = f.readline().split()[1:]
    tick = os.sysconf("SC_CLK_TCK")
    names = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")
    return {n: int(v) / tick for n, v in zip(names, fields, strict=False)}


def cores(before: dict[str, float], after: dict[str, float], wall: float) -> dict[str, float]:
    return {k: (after[k] - before[k]) / wall for k in ("softirq", "idle", "steal")}


def _ms(v: float | None) -> str:
    return "-" if v is None or v != v else f"{v:.1f} ms"


def shed_figures(by_status: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Count and latency of the refusals (503 and 429) together; the p99 is the worse of the two."""
    parts = [by_status[str(code)] for code in SHED if str(code) in by_status]
    if not parts:
        return {"count": 0, "p50_ms": float("nan"), "p99_ms": float("nan")}
    top = max(parts, key=lambda f: f["count"])
    return {"count": sum(f["count"] for f in parts), "p50_ms": top["p50_ms"], "p99_ms": max(f["p99_ms"] for f in parts)}


def markdown(fig: dict[str, Any]) -> str:
    o, c = fig["overload"], fig["criteria"]
    pc, oc = fig["peak"]["cpu_cores"], o["cpu_cores"]
    extra = "".join(f", {k}={v}" for k, v in fig["extra_settings"].items())
    rounds = ", ".join(f"{r['req_per_s']:.0f}" for r in fig["peak"]["rounds"])
    nginx_cpu = f", nginx {oc['nginx']:.2f}" if "nginx" in oc else ""
    lines = [
        "# Overload with real chunk builds",
        "",
        f"Run {fig['started_utc']} - {fig['finished_utc']} UTC, command `{fig['command']}`.",
        f"Load average before / after: {fig['loadavg_before']} / {fig['loadavg_after']}"
        " (2 cores; other engineers' benchmarks may share the machine).",
        f"Server: {fig['workers']} pool workers, queue_limit {fig['queue_limit']}, cache budget "
        f"{fig['cache_mib']:.0f} MiB{extra}; client: overget (C, open loop, in benchmarks/bench_overload.py)"
        + (f", from {fig['sources']} addresses" if fig.get("sources") else "")
        + (f"; through docker/nginx.conf on loopback (chunk requests in progress capped at "
           f"{fig['nginx_inprogress_cap']})" if fig.get("nginx") else "")
        + ".",
        "",
        "## Criteria",
        "",
        "| criterion | measured | limit | result |",
        "|---|---:|---:|---|",
    ]
    for name, v in c.items():
        lines.append(f"| {name} | {v['measured']} | {v['limit']} | {'PASS' if v['pass'] else 'FAIL'} |")
    lines += [
        "",
        "## Figures",
        "",
        f"- Peak (closed loop, {fig['peak']['connections']} connections, distinct cold surface chunks, best of "
        f"{len(fig['peak']['rounds'])} x {fig['peak']['seconds']:g} s): **{fig['peak']['chunks_per_s']:.0f} chunks/s** "
        f"(rounds: {rounds}); CPU meanwhile: server event loop {pc['server_event_loop']:.2f} cores "
        f"({pc['server_event_loop_kernel']:.2f} in the kernel), pool workers {pc['pool_workers']:.2f}; "
        f"machine-wide softirq {pc['softirq']:.2f}, idle {pc['idle']:.2f}, steal {pc['steal']:.2f}.",
        f"- Offered: asked {o['rate_asked']:.0f} req/s ({fig['factor']:g}x) for {o['seconds']:g} s on up to "
        f"{fig['max_conn']} connections: sent {o['sent']} of {o['scheduled']} scheduled "
        f"(**{o['offered_per_s']:.0f} req/s**), {o['skipped_no_connection']} skipped (no free connection), "
        f"{o['late_over_5ms']} sent > 5 ms late, {o['connections_opened']} connections opened, "
        f"{o['unfinished']} unanswered at the end; client CPU {o['client_cpu_s']:.2f} s.",
        f"- Served: {o['served_in_window']} 200s within the window = **{o['served_per_s']:.0f} chunks/s** "
        f"({c_ratio(fig):.0%} of peak); per second: {', '.join(str(x) for x in o['served_each_second'])}.",
        f"- 503s answered per second: {', '.join(str(x) for x in o['shed_each_second'])}.",
        f"- CPU (cores, over the phase): server event loop {oc['server_event_loop']:.2f} "
        f"({oc['server_event_loop_kernel']:.2f} in the kernel), pool workers {oc['pool_workers']:.2f}, "
        f"overget {oc['client']:.2f}{nginx_cpu}; machine-wide softirq {oc['softirq']:.2f}, idle {oc['idle']:.2f}, "
        f"steal {oc['steal']:.2f}.",
        f"- Retry-After on refusals: {', '.join(f'{k}: {v}' for k, v in o['retry_after'].items()) or 'no 503s'}.",
        f"- /healthz every 20 ms on its own connection: {o['healthz_probes']} probes, p50 {_ms(o['healthz_p50_ms'])}, "
        f"p99 {_ms(o['healthz_p99_ms'])}, max {_ms(o['healthz_max_ms'])}, non-200 {o['healthz_non200']}.",
        f"- RSS (server + workers): idle {fig['idle_rss_mib']:.0f} MiB, peak {fig['peak_rss_mib']:.0f} MiB; "
        f"cache after {fig['after']['cache_bytes'] / MiB:.0f} MiB; queue after {fig['after']['queue_depth']:.0f}, "
        f"jobs in flight {fig['after']['jobs_in_flight']:.0f}.",
        "",
        "| status | count | p50 (from scheduled send) | p99 |",
        "|---|---:|---:|---:|",
    ]
    for status, s in o["by_status"].items():
        lines.append(f"| {status} | {s['count']} | {_ms(s['p50_ms'])} | {_ms(s['p99_ms'])} |")
    return "\n".join(lines) + "\n"


def c_ratio(fig: dict[str, Any]) -> float:
    return fig["overload"]["served_per_s"] / fig["peak"]["chunks_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache-mib", type=float, default=1024)
    ap.add_argument("--factor", type=float, default=4.0)
    ap.add_argument("--seconds", type=float, default=9.0, help="length of the overload phase")
    ap.add_argument("--peak-seconds", type=float, default=4.0)
    ap.add_argument("--peak-rounds", type=int, default=2)
    ap.add_argument("--peak-conn", type=int, default=12)
    ap.add_argument("--max-conn", type=int, default=2000)
    ap.add_argument("--shed-p99-ms", type=float, default=50.0, help="limit of the 503s' p99")
    ap.add_argument("--healthz-p99-ms", type=float, default=100.0, help="limit of the /healthz probes' p99")
    ap.add_argument(
        "--setting", action="append", default=[], metavar="KEY=VALUE", help="extra WORLDGEN_KEY server setting"
    )
    ap.add_argument(
        "--nginx", action="store_true",
        help="offer the overload through docker/nginx.conf (real nginx on loopback) in front of the server",
    )
    ap.add_argument("--sources", type=int, default=0, help="spread the overload over N client addresses (127.0.0.2..)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "overload-results")
    a = ap.parse_args()
    import cclient  # the shared coldget client (benchmarks/coldget.c)

    fig: dict[str, Any] = {
        "command": "python benchmarks/bench_overload.py " + " ".join(sys.argv[1:]),
        "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "loadavg_before": " ".join(f"{x:.2f}" for x in os.getloadavg()),
        "workers": a.workers,
        "cache_mib": a.cache_mib,
        "factor": a.factor,
        "max_conn": a.max_conn,
        "nginx": a.nginx,
        "sources": a.sources,
        "nofile": raise_nofile(max(20000, a.max_conn + 1000)),
    }
    tools = tempfile.TemporaryDirectory()
    overget = build_overget(Path(tools.name))
    try:
        coldget = cclient.build(Path(tools.name))
    except RuntimeError as exc:
        raise SystemExit(str(exc)) from None
    extra = dict(kv.split("=", 1) for kv in a.setting)
    fig["extra_settings"] = extra
    fig["queue_limit"] = int(extra.get("queue_limit", 256))  # 256: the server's default
    srv = start_server({"workers": a.workers, "cache_bytes": int(a.cache_mib * MiB), **extra})
    proxy: RunningNginx | None = None
    try:
        # warm-up: a few builds per worker, so idle RSS includes what the first builds map in
        run_overget(overget, srv.port, distinct_paths(200, "warm"), 100, 2.0, 16)
        drained(srv, timeout=30.0)
        fig["idle_rss_mib"] = srv.rss() / MiB
        print(f"idle RSS {fig['idle_rss_mib']:.0f} MiB; peak ...", flush=True)
        cpu0, m0, t0 = cpu_split(srv), machine_cpu(), time.monotonic()
        fig["peak"] = peak_rate(coldget, srv.url, a.peak_seconds, a.peak_conn, a.peak_rounds)
        cpu1, m1, wall = cpu_split(srv), machine_cpu(), time.monotonic() - t0
        fig["peak"]["cpu_cores"] = {
            "server_event_loop": (cpu1[0] - cpu0[0]) / wall,
            "server_event_loop_kernel": (cpu1[1] - cpu0[1]) / wall,
            "pool_workers": (cpu1[2] - cpu0[2]) / wall,
            **cores(m0, m1, wall),
        }
        peak = fig["peak"]["chunks_per_s"]
        drained(srv, timeout=30.0)
        rate = a.factor * peak
        print(f"peak {peak:.0f} chunks/s; offering {rate:.0f} req/s for {a.seconds:g} s ...", flush=True)
        paths = distinct_paths(int(rate * a.seconds) + 10, "over")
        port = srv.port
        if a.nginx:
            # The shipped nginx.conf, its overload cap sized to this one server (queue + slots).
            capacity = fig["queue_limit"] + 2 * a.workers
            proxy = start_nginx(f"127.0.0.1:{srv.port}", Path(tools.name), {"limit_conn inprogress": str(capacity)})
            port = proxy.port
            fig["nginx_inprogress_cap"] = capacity
        srv.peak_rss = 0
        cpu0, m0, t0 = cpu_split(srv), machine_cpu(), time.monotonic()
        nginx0 = proxy.cpu_seconds() if proxy else 0.0
        with srv.sampling(0.1):
            run = run_overget(overget, port, paths, rate, a.seconds, a.max_conn, sources=a.sources)
        cpu1, m1, machine_wall = cpu_split(srv), machine_cpu(), time.monotonic() - t0
        fig["peak_rss_mib"] = srv.peak_rss / MiB
        fig["overload"] = summarise(run, rate, a.seconds)
        # where the 2 cores went during the overload phase (CPU seconds over its wall time)
        wall = run["counters"]["seconds"]
        fig["overload"]["cpu_cores"] = {
            "server_event_loop": (cpu1[0] - cpu0[0]) / wall,
            "server_event_loop_kernel": (cpu1[1] - cpu0[1]) / wall,
            "pool_workers": (cpu1[2] - cpu0[2]) / wall,
            "client": run["client_cpu_s"] / wall,
            **({"nginx": (proxy.cpu_seconds() - nginx0) / wall} if proxy else {}),
            **cores(m0, m1, machine_wall),  # machine-wide, over the client's whole run
        }
        fig["after"] = drained(srv, timeout=30.0)
    finally:
        if proxy:
            proxy.stop()
        srv.stop()
        tools.cleanup()
    fig["loadavg_after"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    fig["finished_utc"] = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    o = fig["overload"]
    shed = shed_figures(o["by_status"])
    rss_limit = fig["idle_rss_mib"] + a.cache_mib + OVERHEAD_MIB
    shed_ok = shed["count"] > 0 and shed["p99_ms"] < a.shed_p99_ms and "absent" not in o["retry_after"]
    fig["criteria"] = {
        "served >= 80% of peak": {
            "measured": f"{o['served_per_s']:.0f}/s = {c_ratio(fig):.0%} of {fig['peak']['chunks_per_s']:.0f}/s",
            "limit": ">= 80%",
            "pass": c_ratio(fig) >= 0.8,
        },
        "/healthz p99": {
            "measured": _ms(o["healthz_p99_ms"]),
            "limit": f"< {a.healthz_p99_ms:g} ms",
            "pass": o["healthz_probes"] > 0 and o["healthz_p99_ms"] < a.healthz_p99_ms and o["healthz_non200"] == 0,
        },
        "503s quick, with Retry-After": {
            "measured": f"{shed['count']} shed, p50 {_ms(shed['p50_ms'])}, p99 {_ms(shed['p99_ms'])}",
            "limit": f"> 0 shed, p99 < {a.shed_p99_ms:g} ms, all with Retry-After",
            "pass": shed_ok,
        },
        "peak RSS <= idle + budget + 64 MiB": {
            "measured": f"{fig['peak_rss_mib']:.0f} MiB",
            "limit": f"<= {rss_limit:.0f} MiB",
            "pass": fig["peak_rss_mib"] <= rss_limit,
        },
    }
    # the raw counts per status are in the JSON; NaN is not JSON, so write null
    text = json.dumps(fig, indent=2, default=str).replace("NaN", "null")
    a.out.with_suffix(".json").write_text(text + "\n")
    a.out.with_suffix(".md").write_text(markdown(fig))
    print(markdown(fig))


if __name__ == "__main__":
    main()
