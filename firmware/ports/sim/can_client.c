/* The sim port's CAN controller: a socketcand-protocol client of the bus simulator (tdcr.can.busim). */
#define _DEFAULT_SOURCE
#include "ports/sim/can_client.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

static void lost_bus(sim_can_client_t *c, const char *why)
{
    if (c->fd >= 0) {
        /* An unplugged cable: the firmware keeps running, its watchdog deals with the silence. */
        fprintf(stderr, "tdcr-sim: CAN bus connection lost (%s); running without a bus\n", why);
        close(c->fd);
        c->fd = -1;
    }
    c->out_len = 0;
    c->in_len = c->in_pos = 0;
}

/* ---- handshake (blocking, with a bound) -------------------------------------------------- */

static bool send_all(int fd, const char *text)
{
    size_t len = strlen(text);
    while (len > 0) {
        ssize_t n = send(fd, text, len, MSG_NOSIGNAL);
        if (n <= 0) {
            return false;
        }
        text += n;
        len -= (size_t)n;
    }
    return true;
}

/* Read one `< ... >` message into msg (without the brackets); false on timeout or EOF. */
static bool read_message(sim_can_client_t *c, char *msg, size_t max, int timeout_ms)
{
    for (;;) {
        char *start = memchr(c->in + c->in_pos, '<', c->in_len - c->in_pos);
        char *end = start ? memchr(start, '>', (size_t)(c->in + c->in_len - start)) : NULL;
        if (end != NULL) {
            size_t n = (size_t)(end - start - 1);
            n = n < max - 1 ? n : max - 1;
            memcpy(msg, start + 1, n);
            msg[n] = '\0';
            c->in_pos = (size_t)(end + 1 - c->in);
            return true;
        }
        struct pollfd p = {c->fd, POLLIN, 0};
        if (poll(&p, 1, timeout_ms) <= 0 || c->in_len == sizeof c->in) {
            return false;
        }
        ssize_t got = recv(c->fd, c->in + c->in_len, sizeof c->in - c->in_len, 0);
        if (got <= 0) {
            return false;
        }
        c->in_len += (size_t)got;
    }
}

static bool expect(sim_can_client_t *c, const char *want, int timeout_ms)
{
    char msg[128];
    if (!read_message(c, msg, sizeof msg, timeout_ms)) {
        fprintf(stderr, "tdcr-sim: CAN bus: no '< %s >' from the server\n", want);
        return false;
    }
    char word[32] = {0};
    if (sscanf(msg, " %31s", word) != 1 || strcmp(word, want) != 0) {
        fprintf(stderr, "tdcr-sim: CAN bus: expected '< %s >', got '<%s>'\n", want, msg);
        return false;
    }
    return true;
}

static int open_socket(const char *host, const char *port, int timeout_ms)
{
    struct addrinfo hints = {0}, *found = NULL;
    hints.ai_family = AF_INET;
    hints.ai_socktype = SOCK_STREAM;
    if (getaddrinfo(host, port, &hints, &found) != 0 || found == NULL) {
        fprintf(stderr, "tdcr-sim: CAN bus: cannot resolve %s:%s\n", host, port);
        return -1;
    }
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    bool ok = fd >= 0;
    if (ok) {
        /* Connect without blocking, then wait a bounded time for it to finish. */
        fcntl(fd, F_SETFL, O_NONBLOCK);
        int r = connect(fd, found->ai_addr, found->ai_addrlen);
        if (r != 0 && errno == EINPROGRESS) {
            struct pollfd p = {fd, POLLOUT, 0};
            int err = 0;
            socklen_t len = sizeof err;
            r = (poll(&p, 1, timeout_ms) == 1 &&
                 getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) == 0 && err == 0) ? 0 : -1;
        }
        ok = r == 0;
        fcntl(fd, F_SETFL, 0);
    }
    freeaddrinfo(found);
    if (!ok) {
        fprintf(stderr, "tdcr-sim: CAN bus: cannot connect to %s:%s: %s\n", host, port,
                strerror(errno));
        if (fd >= 0) {
            close(fd);
        }
        return -1;
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);  /* frames are tiny and urgent */
    return fd;
}

bool sim_can_connect(sim_can_client_t *c, const char *spec, int timeout_ms)
{
    memset(c, 0, sizeof *c);
    c->fd = -1;
    char host[256], port[16], channel[64];
    if (sscanf(spec, "%255[^:]:%15[0-9]:%63s", host, port, channel) != 3) {
        fprintf(stderr, "tdcr-sim: --can wants HOST:PORT:CHANNEL, got '%s'\n", spec);
        return false;
    }
    c->fd = open_socket(host, port, timeout_ms);
    if (c->fd < 0) {
        return false;
    }
    char open_cmd[96];
    snprintf(open_cmd, sizeof open_cmd, "< open %s >", channel);
    bool ok = expect(c, "hi", timeout_ms) && send_all(c->fd, open_cmd) &&
              expect(c, "ok", timeout_ms) && send_all(c->fd, "< rawmode >") &&
              expect(c, "ok", timeout_ms);
    if (!ok) {
        close(c->fd);
        c->fd = -1;
        return false;
    }
    fcntl(c->fd, F_SETFL, O_NONBLOCK);
    return true;
}

/* ---- running: non-blocking --------------------------------------------------------------- */

void sim_can_pump(sim_can_client_t *c)
{
    if (c->fd < 0) {
        return;
    }
    if (c->in_pos > 0) {  /* keep the unparsed tail at the front */
        memmove(c->in, c->in + c->in_pos, c->in_len - c->in_pos);
        c->in_len -= c->in_pos;
        c->in_pos = 0;
    }
    if (c->in_len == sizeof c->in) {
        c->in_len = 0;  /* a full buffer with no complete message is not the protocol: resync */
        c->lines_ignored++;
    }
    ssize_t got = recv(c->fd, c->in + c->in_len, sizeof c->in - c->in_len, 0);
    if (got > 0) {
        c->in_len += (size_t)got;
    } else if (got == 0) {
        lost_bus(c, "closed by the bus");
    } else if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
        lost_bus(c, strerror(errno));
    }
}

void sim_can_flush(sim_can_client_t *c)
{
    if (c->fd < 0 || c->out_len == 0) {
        return;
    }
    ssize_t n = send(c->fd, c->out, c->out_len, MSG_NOSIGNAL);
    if (n > 0) {
        memmove(c->out, c->out + n, c->out_len - (size_t)n);
        c->out_len -= (size_t)n;
    } else if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
        lost_bus(c, strerror(errno));
    }
}

static int hex_digit(char ch)
{
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    return -1;
}

/* `frame ID SECS.USECS HEX`: true with the frame filled for an extended-id data frame. */
static bool parse_frame(const char *msg, can_frame_t *frame)
{
    char id_text[16], stamp[32], data[2 * CAN_CLASSIC_MAX_DATA + 2] = "";
    int fields = sscanf(msg, " frame %15s %31s %17s", id_text, stamp, data);
    if (fields < 2 || strlen(id_text) != 8) {
        return false;  /* 3 id digits are a standard 11-bit frame: never ours */
    }
    char *end = NULL;
    unsigned long id = strtoul(id_text, &end, 16);
    size_t hex_len = strlen(data);
    if (*end != '\0' || id > CAN_ID_MASK || hex_len % 2 != 0 ||
        hex_len > 2 * CAN_CLASSIC_MAX_DATA) {
        return false;
    }
    frame->id = (uint32_t)id;
    frame->dlc = (uint8_t)(hex_len / 2);
    for (size_t i = 0; i < frame->dlc; i++) {
        int hi = hex_digit(data[2 * i]), lo = hex_digit(data[2 * i + 1]);
        if (hi < 0 || lo < 0) {
            return false;
        }
        frame->data[i] = (uint8_t)(hi << 4 | lo);
    }
    return true;
}

static bool driver_receive(void *ctx, can_frame_t *frame)
{
    sim_can_client_t *c = ctx;
    for (;;) {
        char *base = c->in + c->in_pos;
        size_t avail = c->in_len - c->in_pos;
        char *start = memchr(base, '<', avail);
        char *end = start ? memchr(start, '>', avail - (size_t)(start - base)) : NULL;
        if (end == NULL) {
            return false;  /* the rest of the message has not arrived yet */
        }
        char msg[128];
        size_t n = (size_t)(end - start - 1);
        c->in_pos = (size_t)(end + 1 - c->in);
        if (n >= sizeof msg) {
            c->lines_ignored++;
            continue;
        }
        memcpy(msg, start + 1, n);
        msg[n] = '\0';
        if (parse_frame(msg, frame)) {
            c->frames_received++;
            return true;
        }
        c->lines_ignored++;  /* `< ok >`, `< error ... >`, standard frames */
    }
}

static bool driver_send(void *ctx, const can_frame_t *frame)
{
    sim_can_client_t *c = ctx;
    if (c->fd < 0 || sizeof c->out - c->out_len < SIM_CAN_SEND_MAX || frame->dlc > CAN_CLASSIC_MAX_DATA) {
        return false;  /* no bus, or the socket is behind: the transport keeps the frame */
    }
    char *p = c->out + c->out_len;
    int n = sprintf(p, "< send %08X %X", (unsigned)(frame->id & CAN_ID_MASK), frame->dlc);
    for (uint8_t i = 0; i < frame->dlc; i++) {
        n += sprintf(p + n, " %02X", frame->data[i]);
    }
    n += sprintf(p + n, " >");
    c->out_len += (size_t)n;
    c->frames_sent++;
    return true;
}

can_driver_t sim_can_driver(sim_can_client_t *c)
{
    can_driver_t d = {driver_send, driver_receive, c};
    return d;
}

void sim_can_close(sim_can_client_t *c)
{
    if (c->fd >= 0) {
        sim_can_flush(c);
        close(c->fd);
        c->fd = -1;
    }
}
