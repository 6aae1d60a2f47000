/* coldget: a minimal HTTP/1.1 load client for the benchmarks' cold rounds (benchmarks/cclient.py).
 *
 * Usage: coldget HOST PORT CONNECTIONS SECONDS PATHFILE [HEADER ...]
 *
 * Each of CONNECTIONS keep-alive connections to HOST (an IPv4 address) sends one GET at a time,
 * taking the next path of PATHFILE (one per line, in order). Each HEADER argument is a raw request
 * header line ("Accept-Encoding: zstd") sent with every request, after Host.
 *
 * SECONDS > 0: requests go out until SECONDS have passed (the answers still in flight then are not
 * counted); running out of paths before that is an error (exit 3).
 * SECONDS = 0: every path of PATHFILE is fetched exactly once, then coldget stops.
 * Either way, 60 s without any answer is an error (exit 4).
 *
 * It prints one line:
 *   "requests N non2xx K bytes B seconds S empty E 1xx A 2xx B 3xx C 4xx D 5xx F reconnects R"
 * N counts the complete responses, K those whose status is not 2xx, B their body bytes (complete
 * responses only), S the seconds from the first send to the end; E the 200 responses whose body is
 * at most COLDGET_EMPTY_MAX bytes (environment variable; default -1: none are counted), then the
 * responses per status class.
 *
 * A response with "Connection: close" (nginx's keepalive_requests) is followed by a new connection
 * for that slot, counted as "reconnects R" at the end of the line.
 *
 * Responses must carry Content-Length (the service always sends it). It does what wrk does for
 * these rounds with less CPU per response: it reads the head (and what follows it in the same
 * 16 KiB read), then discards the rest of the body inside the kernel (recv with MSG_TRUNC: counted,
 * not copied) instead of wrk's 8 KiB reads through its HTTP parser, so more of the machine's cores
 * is left to the server under test.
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
#define STALL_S 60.0

struct conn {
    int fd;
    int busy;         /* a request is out */
    int status;       /* the answer's status code (once its head is read) */
    int close;        /* the answer said "Connection: close" */
    char *buf;
    size_t have;      /* header bytes held (until the blank line) */
    long long remain; /* body bytes still to come; -1 while reading the head */
    long long length; /* the answer's Content-Length */
};

static char **paths;
static size_t npaths, next_path;
static const char *host;
static char *extra;       /* the HEADER arguments, each followed by CRLF */
static char *req;         /* the request being formatted */
static size_t req_cap;
static int timed;         /* SECONDS > 0 */
static int ep;
static struct sockaddr_in addr;

/* Connect c (blocking), then make it non-blocking and watch it; 0, or -1 with errno set. */
static int open_conn(struct conn *c) {
    c->fd = socket(AF_INET, SOCK_STREAM, 0);
    if (c->fd < 0) return -1;
    int one = 1;
    setsockopt(c->fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    if (connect(c->fd, (struct sockaddr *)&addr, sizeof addr) != 0) return -1;
    fcntl(c->fd, F_SETFL, O_NONBLOCK);
    c->have = 0;
    c->remain = -1;
    c->busy = c->close = 0;
    struct epoll_event ev = {.events = EPOLLIN, .data.ptr = c};
    return epoll_ctl(ep, EPOLL_CTL_ADD, c->fd, &ev);
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec / 1e9;
}

/* Send the next path's GET on c: 1 when sent, 0 when no path is left (SECONDS = 0), -1 on error. */
static int send_request(struct conn *c) {
    if (next_path >= npaths) {
        if (timed) {
            fprintf(stderr, "coldget: the path list was exhausted\n");
            exit(3);
        }
        return 0;
    }
    int n = snprintf(req, req_cap, "GET %s HTTP/1.1\r\nHost: %s\r\n%s\r\n", paths[next_path++], host, extra);
    if (n <= 0 || (size_t)n >= req_cap) return -1;
    /* a request is small: the socket buffer always takes it whole */
    if (write(c->fd, req, (size_t)n) != n) return -1;
    c->busy = 1;
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: coldget HOST PORT CONNECTIONS SECONDS PATHFILE [HEADER ...]\n");
        return 2;
    }
    host = argv[1];
    int port = atoi(argv[2]), nconn = atoi(argv[3]);
    double seconds = atof(argv[4]);
    timed = seconds > 0;
    if (nconn < 1 || seconds < 0) {
        fprintf(stderr, "coldget: CONNECTIONS must be >= 1 and SECONDS >= 0\n");
        return 2;
    }
    const char *em = getenv("COLDGET_EMPTY_MAX");
    long long empty_max = em && *em ? atoll(em) : -1;

    size_t extra_len = 0;
    for (int i = 6; i < argc; i++) extra_len += strlen(argv[i]) + 2;
    extra = malloc(extra_len + 1);
    char *e = extra;
    for (int i = 6; i < argc; i++) {
        if (strpbrk(argv[i], "\r\n")) { fprintf(stderr, "coldget: a HEADER holds a line break\n"); return 2; }
        size_t k = strlen(argv[i]);
        memcpy(e, argv[i], k);
        memcpy(e + k, "\r\n", 2);
        e += k + 2;
    }
    *e = 0;

    FILE *f = fopen(argv[5], "r");
    if (!f) { perror("coldget: paths"); return 2; }
    size_t cap = 1024, longest = 0;
    paths = malloc(cap * sizeof *paths);
    char line[4096];
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        if (!*line) continue;
        if (npaths == cap) paths = realloc(paths, (cap *= 2) * sizeof *paths);
        paths[npaths++] = strdup(line);
        if (strlen(line) > longest) longest = strlen(line);
    }
    fclose(f);
    req_cap = longest + strlen(host) + extra_len + 64;
    req = malloc(req_cap);

    addr.sin_family = AF_INET;
    addr.sin_port = htons((unsigned short)port);
    if (inet_pton(AF_INET, host, &addr.sin_addr) != 1) {
        fprintf(stderr, "coldget: HOST must be an IPv4 address\n");
        return 2;
    }
    if (!timed && (size_t)nconn > npaths) nconn = npaths ? (int)npaths : 1; /* no idle connections */
    ep = epoll_create1(0);
    struct conn *conns = calloc((size_t)nconn, sizeof *conns);
    for (int i = 0; i < nconn; i++) {
        conns[i].buf = malloc(BUF);
        if (open_conn(&conns[i])) { perror("coldget: connect"); return 1; }
    }
    long long done = 0, non2xx = 0, bytes = 0, empty = 0, classes[6] = {0}, reconnects = 0;
    long long out = 0; /* requests out */
    double t0 = now(), end = t0 + seconds, last = t0;
    for (int i = 0; i < nconn; i++) {
        int s = send_request(&conns[i]);
        if (s < 0) { perror("coldget: write"); return 1; }
        out += s;
    }
    struct epoll_event evs[64];
    for (;;) {
        double t = now();
        if (timed ? t >= end : out == 0) break;
        if (t - last > STALL_S) { fprintf(stderr, "coldget: no answer for %.0f s\n", STALL_S); return 4; }
        double left = timed ? end - t : STALL_S;
        if (left > STALL_S) left = STALL_S;
        int n = epoll_wait(ep, evs, 64, (int)(left * 1000) + 1);
        if (n < 0 && errno == EINTR) continue;
        if (n < 0) { perror("coldget: epoll_wait"); return 1; }
        for (int k = 0; k < n; k++) {
            struct conn *c = evs[k].data.ptr;
            for (;;) {
                ssize_t r;
                if (c->remain < 0) /* the head: read it */
                    r = recv(c->fd, c->buf + c->have, BUF - c->have, MSG_DONTWAIT);
                else /* the body: count it, do not copy it */
                    r = recv(c->fd, NULL, c->remain < DISCARD ? (size_t)c->remain : DISCARD, MSG_TRUNC | MSG_DONTWAIT);
                if (r < 0 && (errno == EAGAIN || errno == EINTR)) break;
                if (r <= 0) {
                    if (!c->busy) { /* an idle connection (SECONDS = 0, no path left) closed by the server */
                        epoll_ctl(ep, EPOLL_CTL_DEL, c->fd, NULL);
                        break;
                    }
                    fprintf(stderr, "coldget: the server closed a connection\n");
                    return 1;
                }
                size_t got = (size_t)r, used = 0;
                if (c->remain < 0) { /* still in the head */
                    c->have += got;
                    char *eoh = memmem(c->buf, c->have, "\r\n\r\n", 4);
                    if (!eoh) {
                        if (c->have == BUF) { fprintf(stderr, "coldget: response head too large\n"); return 1; }
                        continue;
                    }
                    size_t head = (size_t)(eoh - c->buf) + 4;
                    c->status = 0;
                    if (c->have >= 12 && strncmp(c->buf, "HTTP/1.", 7) == 0)
                        c->status = atoi(c->buf + 9);
                    long long len = -1;
                    c->close = 0;
                    for (char *p = c->buf; p < eoh; p++) {
                        if (*p != '\n') continue;
                        if (strncasecmp(p + 1, "content-length:", 15) == 0) {
                            len = atoll(p + 16);
                        } else if (strncasecmp(p + 1, "connection:", 11) == 0) {
                            char *v = p + 12;
                            while (*v == ' ' || *v == '\t') v++;
                            c->close = strncasecmp(v, "close", 5) == 0;
                        }
                    }
                    if (len < 0) { fprintf(stderr, "coldget: a response without Content-Length\n"); return 1; }
                    c->remain = c->length = len;
                    used = head;
                    got = c->have;
                    c->have = 0;
                }
                long long body = (long long)(got - used);
                if (body > c->remain) { fprintf(stderr, "coldget: more bytes than Content-Length\n"); return 1; }
                c->remain -= body;
                if (c->remain == 0) {
                    done++;
                    out--;
                    c->busy = 0;
                    c->remain = -1;
                    bytes += c->length;
                    if (c->status < 200 || c->status > 299) non2xx++;
                    if (c->status == 200 && c->length <= empty_max) empty++;
                    classes[c->status >= 100 && c->status < 600 ? c->status / 100 : 0]++;
                    last = now();
                    if (c->close) { /* the server closes this one: the slot gets a new connection */
                        epoll_ctl(ep, EPOLL_CTL_DEL, c->fd, NULL);
                        close(c->fd);
                        if (open_conn(c)) { perror("coldget: reconnect"); return 1; }
                        reconnects++;
                    }
                    if (!timed || last < end) {
                        int s = send_request(c);
                        if (s < 0) { perror("coldget: write"); return 1; }
                        out += s;
                    }
                }
            }
        }
    }
    double dt = now() - t0;
    printf("requests %lld non2xx %lld bytes %lld seconds %.6f empty %lld 1xx %lld 2xx %lld 3xx %lld 4xx %lld 5xx %lld "
           "reconnects %lld\n",
           done, non2xx, bytes, dt, empty, classes[1], classes[2], classes[3], classes[4], classes[5], reconnects);
    return 0;
}
