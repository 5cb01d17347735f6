/* snprintf/vsnprintf for the stm32f4 port: newlib-nano's pull in malloc and print nothing for %g. */
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

/*
 * The core formats its STATUSTEXT messages with vsnprintf (core/events.c). newlib-nano's
 * version references _malloc_r (for streams that grow, never for a fixed buffer), which drags
 * malloc and _sbrk into the image, and without -u _printf_float it silently drops %g/%f. This
 * replacement is defined here so the linker never takes newlib's: no allocation, no locale, C99
 * semantics for what the firmware uses: flags - 0 + space, width, precision (also *), length
 * hh h l ll z j t, conversions d i u x X o c s p % and f e g (6 significant digits by default,
 * float precision: enough for operator messages, not for data exchange). Unknown conversions
 * are copied literally so a mistake shows in the message instead of desynchronising va_args.
 * Host-tested against the C library's snprintf (tests/firmware/test_stm32f4_logic).
 */

typedef struct {
    char *buf;
    size_t size;
    size_t len;      /* characters the full output needs, as C's snprintf returns */
} out_t;

typedef struct {
    bool left, zero, plus, space;
    int width;
    int precision;   /* -1: not given */
} spec_t;

static void put(out_t *o, char c)
{
    if (o->len + 1 < o->size) {
        o->buf[o->len] = c;
    }
    o->len++;
}

/* Emit sign/prefix, then body padded to the field width. */
static void put_field(out_t *o, const spec_t *s, const char *prefix, const char *body, size_t body_len,
                      bool zero_padding_allowed)
{
    size_t prefix_len = 0;
    while (prefix[prefix_len] != '\0') {
        prefix_len++;
    }
    size_t total = prefix_len + body_len;
    size_t pad = s->width > 0 && (size_t)s->width > total ? (size_t)s->width - total : 0;
    bool zero = s->zero && !s->left && zero_padding_allowed;
    if (!s->left && !zero) {
        for (size_t i = 0; i < pad; i++) {
            put(o, ' ');
        }
    }
    for (size_t i = 0; i < prefix_len; i++) {
        put(o, prefix[i]);
    }
    if (zero) {
        for (size_t i = 0; i < pad; i++) {
            put(o, '0');
        }
    }
    for (size_t i = 0; i < body_len; i++) {
        put(o, body[i]);
    }
    if (s->left) {
        for (size_t i = 0; i < pad; i++) {
            put(o, ' ');
        }
    }
}

/* Digits of v in base, most significant first, into tmp (at least 24 bytes); returns count. */
static size_t unsigned_digits(char *tmp, uint64_t v, unsigned base, bool upper)
{
    const char *digits = upper ? "0123456789ABCDEF" : "0123456789abcdef";
    char rev[24];
    size_t n = 0;
    if (v <= UINT32_MAX) {
        uint32_t v32 = (uint32_t)v;   /* the common case, without 64-bit division */
        do {
            rev[n++] = digits[v32 % base];
            v32 /= base;
        } while (v32 != 0);
    } else {
        do {
            rev[n++] = digits[v % base];
            v /= base;
        } while (v != 0);
    }
    for (size_t i = 0; i < n; i++) {
        tmp[i] = rev[n - 1 - i];
    }
    return n;
}

static void put_integer(out_t *o, const spec_t *s, uint64_t magnitude, bool negative, unsigned base,
                        bool upper, const char *base_prefix)
{
    char tmp[48];
    size_t n = 0;
    char digits[24];
    size_t nd = (s->precision == 0 && magnitude == 0) ? 0 : unsigned_digits(digits, magnitude, base, upper);
    for (int i = (int)nd; i < s->precision && n < 24; i++) {
        tmp[n++] = '0';   /* precision: minimum number of digits */
    }
    for (size_t i = 0; i < nd; i++) {
        tmp[n++] = digits[i];
    }
    const char *sign = negative ? "-" : (s->plus ? "+" : (s->space ? " " : ""));
    char prefix[4] = {0};
    size_t p = 0;
    for (const char *c = sign; *c != '\0'; c++) {
        prefix[p++] = *c;
    }
    for (const char *c = base_prefix; *c != '\0'; c++) {
        prefix[p++] = *c;
    }
    put_field(o, s, prefix, tmp, n, s->precision < 0);
}

/* ---- floating point, in single precision (hardware FPU) ---- */

static uint32_t pow10_u32(int k)
{
    uint32_t p = 1;
    while (k-- > 0) {
        p *= 10u;
    }
    return p;
}

/* Nearest integer, ties to even: what the C library does for exactly representable halves. */
static uint32_t round_half_even(float x)
{
    uint32_t whole = (uint32_t)x;
    float rest = x - (float)whole;
    if (rest > 0.5f || (rest == 0.5f && (whole & 1u))) {
        whole++;
    }
    return whole;
}

/* v > 0 finite: digits = round(v / 10^(e - (sig - 1))) with 10^(sig-1) <= digits < 10^sig. */
static void decimal_digits(float v, int sig, uint32_t *digits, int *exponent)
{
    int e = 0;
    float x = v;
    while (x >= 1e8f) {
        x /= 1e8f;
        e += 8;
    }
    while (x >= 10.0f) {
        x /= 10.0f;
        e++;
    }
    while (x < 1e-7f) {
        x *= 1e8f;
        e -= 8;
    }
    while (x < 1.0f) {
        x *= 10.0f;
        e--;
    }
    float scaled = x * (float)pow10_u32(sig - 1);
    uint32_t d = round_half_even(scaled);
    if (d >= pow10_u32(sig)) {   /* rounding carried into a new digit: 9.9999996 -> 10.00000 */
        d /= 10u;
        e++;
    }
    *digits = d;
    *exponent = e;
}

static void put_float(out_t *o, const spec_t *s, double arg, char conversion, bool upper)
{
    float v = (float)arg;
    bool negative = v < 0.0f || (v == 0.0f && 1.0f / v < 0.0f);
    const char *sign = negative ? "-" : (s->plus ? "+" : (s->space ? " " : ""));
    if (v != v) {
        put_field(o, s, sign, upper ? "NAN" : "nan", 3, false);
        return;
    }
    if (negative) {
        v = -v;
    }
    if (v > 3.4028235e38f) {
        put_field(o, s, sign, upper ? "INF" : "inf", 3, false);
        return;
    }
    int precision = s->precision < 0 ? 6 : (s->precision > 8 ? 8 : s->precision);
    char body[40];
    size_t n = 0;
    bool strip_zeros = false;
    bool exponential;
    uint32_t digits = 0;
    int e = 0;
    int sig;   /* significant digits to show */
    if (conversion == 'g') {
        sig = precision == 0 ? 1 : precision;
        if (v != 0.0f) {
            decimal_digits(v, sig, &digits, &e);
        }
        exponential = v != 0.0f && (e < -4 || e >= sig);
        strip_zeros = true;
    } else if (conversion == 'e') {
        sig = precision + 1 > 9 ? 9 : precision + 1;
        if (v != 0.0f) {
            decimal_digits(v, sig, &digits, &e);
        }
        exponential = true;
    } else {  /* 'f' */
        if (v >= 1e9f) {
            sig = 9;
            decimal_digits(v, sig, &digits, &e);
            exponential = true;  /* out of fixed range for a 32-bit mantissa: say so honestly */
        } else {
            exponential = false;
            uint32_t scale = pow10_u32(precision);
            float whole_f = (float)(uint32_t)v;
            uint32_t whole = (uint32_t)whole_f;
            uint32_t frac = round_half_even((v - whole_f) * (float)scale);
            if (frac >= scale) {
                frac -= scale;
                whole++;
            }
            n += unsigned_digits(body + n, whole, 10, false);
            if (precision > 0) {
                body[n++] = '.';
                char fd[24];
                size_t nf = unsigned_digits(fd, frac, 10, false);
                for (size_t i = nf; i < (size_t)precision; i++) {
                    body[n++] = '0';
                }
                for (size_t i = 0; i < nf; i++) {
                    body[n++] = fd[i];
                }
            }
            put_field(o, s, sign, body, n, true);
            return;
        }
    }
    char dd[16];
    size_t nd;
    if (v == 0.0f) {
        nd = (size_t)sig;
        for (size_t i = 0; i < nd; i++) {
            dd[i] = '0';
        }
        e = 0;
    } else {
        nd = unsigned_digits(dd, digits, 10, false);
    }
    if (strip_zeros) {
        while (nd > 1 && dd[nd - 1] == '0') {
            nd--;
        }
    }
    if (exponential) {
        body[n++] = dd[0];
        if (nd > 1) {
            body[n++] = '.';
            for (size_t i = 1; i < nd; i++) {
                body[n++] = dd[i];
            }
        }
        body[n++] = upper ? 'E' : 'e';
        body[n++] = e < 0 ? '-' : '+';
        int ae = e < 0 ? -e : e;
        if (ae < 10) {
            body[n++] = '0';
        }
        n += unsigned_digits(body + n, (uint32_t)ae, 10, false);
    } else if (e >= 0) {  /* 'g' fixed: e + 1 digits before the point */
        for (int i = 0; i <= e; i++) {
            body[n++] = (size_t)i < nd ? dd[i] : '0';
        }
        if ((size_t)(e + 1) < nd) {
            body[n++] = '.';
            for (size_t i = (size_t)e + 1; i < nd; i++) {
                body[n++] = dd[i];
            }
        }
    } else {  /* 'g' fixed, below 1: 0.000ddd */
        body[n++] = '0';
        body[n++] = '.';
        for (int i = -1; i > e; i--) {
            body[n++] = '0';
        }
        for (size_t i = 0; i < nd; i++) {
            body[n++] = dd[i];
        }
    }
    put_field(o, s, sign, body, n, true);
}

static int read_number(const char **f)
{
    int v = 0;
    while (**f >= '0' && **f <= '9') {
        v = v * 10 + (**f - '0');
        (*f)++;
    }
    return v;
}

int port_vsnprintf(char *buf, size_t size, const char *fmt, va_list args)
{
    out_t o = {buf, size, 0};
    for (const char *f = fmt; *f != '\0'; f++) {
        if (*f != '%') {
            put(&o, *f);
            continue;
        }
        const char *start = f++;
        spec_t s = {false, false, false, false, 0, -1};
        for (;; f++) {
            if (*f == '-') {
                s.left = true;
            } else if (*f == '0') {
                s.zero = true;
            } else if (*f == '+') {
                s.plus = true;
            } else if (*f == ' ') {
                s.space = true;
            } else if (*f != '#') {
                break;
            }
        }
        if (*f == '*') {
            s.width = va_arg(args, int);
            if (s.width < 0) {
                s.left = true;
                s.width = -s.width;
            }
            f++;
        } else {
            s.width = read_number(&f);
        }
        if (*f == '.') {
            f++;
            if (*f == '*') {
                s.precision = va_arg(args, int);
                f++;
            } else {
                s.precision = read_number(&f);
            }
        }
        char length = 0;   /* 'H' hh, 'h', 'l', 'L' ll, 'z', 'j', 't' */
        if (*f == 'h') {
            length = (f[1] == 'h') ? 'H' : 'h';
            f += (f[1] == 'h') ? 2 : 1;
        } else if (*f == 'l') {
            length = (f[1] == 'l') ? 'L' : 'l';
            f += (f[1] == 'l') ? 2 : 1;
        } else if (*f == 'z' || *f == 'j' || *f == 't') {
            length = *f++;
        }
        char c = *f;
        switch (c) {
        case 'd':
        case 'i': {
            int64_t v;
            switch (length) {
            case 'l': v = va_arg(args, long); break;
            case 'L': v = va_arg(args, long long); break;
            case 'z': v = (int64_t)va_arg(args, size_t); break;
            case 'j': v = va_arg(args, intmax_t); break;
            case 't': v = va_arg(args, ptrdiff_t); break;
            case 'H': v = (signed char)va_arg(args, int); break;
            case 'h': v = (short)va_arg(args, int); break;
            default: v = va_arg(args, int); break;
            }
            uint64_t magnitude = v < 0 ? (uint64_t)0 - (uint64_t)v : (uint64_t)v;
            put_integer(&o, &s, magnitude, v < 0, 10, false, "");
            break;
        }
        case 'u':
        case 'x':
        case 'X':
        case 'o': {
            uint64_t v;
            switch (length) {
            case 'l': v = va_arg(args, unsigned long); break;
            case 'L': v = va_arg(args, unsigned long long); break;
            case 'z': v = va_arg(args, size_t); break;
            case 'j': v = va_arg(args, uintmax_t); break;
            case 't': v = (uint64_t)va_arg(args, ptrdiff_t); break;
            case 'H': v = (unsigned char)va_arg(args, unsigned); break;
            case 'h': v = (unsigned short)va_arg(args, unsigned); break;
            default: v = va_arg(args, unsigned); break;
            }
            s.plus = s.space = false;
            unsigned base = c == 'u' ? 10u : (c == 'o' ? 8u : 16u);
            put_integer(&o, &s, v, false, base, c == 'X', "");
            break;
        }
        case 'p': {
            uintptr_t v = (uintptr_t)va_arg(args, void *);
            s.plus = s.space = false;
            put_integer(&o, &s, v, false, 16, false, "0x");
            break;
        }
        case 'c': {
            char ch = (char)va_arg(args, int);
            put_field(&o, &s, "", &ch, 1, false);
            break;
        }
        case 's': {
            const char *str = va_arg(args, const char *);
            if (str == NULL) {
                str = "(null)";
            }
            size_t n = 0;
            while (str[n] != '\0' && (s.precision < 0 || n < (size_t)s.precision)) {
                n++;
            }
            put_field(&o, &s, "", str, n, false);
            break;
        }
        case 'f':
        case 'F':
        case 'e':
        case 'E':
        case 'g':
        case 'G':
            put_float(&o, &s, va_arg(args, double), (char)(c | 0x20), c < 'a');
            break;
        case '%':
            put(&o, '%');
            break;
        default:
            for (const char *k = start; k <= f && *k != '\0'; k++) {
                put(&o, *k);
            }
            if (c == '\0') {
                f--;  /* a lone trailing '%': stop at the terminator */
            }
            break;
        }
    }
    if (size > 0) {
        buf[o.len < size ? o.len : size - 1] = '\0';
    }
    return (int)o.len;
}

int port_snprintf(char *buf, size_t size, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    int n = port_vsnprintf(buf, size, fmt, args);
    va_end(args);
    return n;
}

#ifndef PORT_FORMAT_KEEP_LIBC_NAMES
/* The names the core calls; defined here, newlib's never get linked. */
int vsnprintf(char *restrict buf, size_t size, const char *restrict fmt, va_list args)
{
    return port_vsnprintf(buf, size, fmt, args);
}

int snprintf(char *restrict buf, size_t size, const char *restrict fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    int n = port_vsnprintf(buf, size, fmt, args);
    va_end(args);
    return n;
}
#endif
