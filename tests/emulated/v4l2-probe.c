/*
 * v4l2-probe: print what a V4L2 capture device offers, for the emulated-hardware
 * tests (tests/emulated/). Build statically on the host so it runs in the busybox
 * initramfs:   gcc -static -O2 -Wall -o v4l2-probe tests/emulated/v4l2-probe.c
 *
 * Usage: v4l2-probe [DEVICE]          (default /dev/video0)
 *
 * For every input (VIDIOC_ENUMINPUT / S_INPUT): the current format, all formats
 * (VIDIOC_ENUM_FMT) with their frame sizes (VIDIOC_ENUM_FRAMESIZES) and, for
 * discrete sizes, frame intervals; the crop rectangles through the selection API
 * (V4L2_SEL_TGT_CROP, _DEFAULT, _BOUNDS) and an attempt to set a smaller crop;
 * DV timings for HDMI-like inputs. Then the controls, and a capture of 3 frames
 * with mmap buffers on input 0.
 * Exit status: 0 when QUERYCAP and the capture worked, 1 otherwise.
 */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>
#include <linux/videodev2.h>

static int fd;

static int xioctl(unsigned long req, void *arg)
{
    int r;
    do {
        r = ioctl(fd, req, arg);
    } while (r < 0 && errno == EINTR);
    return r;
}

static const char *fourcc(unsigned int f, char buf[8])
{
    for (int i = 0; i < 4; i++) {
        char c = (char)((f >> (8 * i)) & 0xff);
        buf[i] = (c >= 32 && c < 127) ? c : '.';
    }
    buf[4] = 0;
    if (f & (1u << 31))
        strcpy(buf + 4, "-BE");
    return buf;
}

static void print_intervals(unsigned int pix, unsigned int w, unsigned int h)
{
    struct v4l2_frmivalenum iv;
    memset(&iv, 0, sizeof iv);
    iv.pixel_format = pix;
    iv.width = w;
    iv.height = h;
    printf(" @");
    for (iv.index = 0; xioctl(VIDIOC_ENUM_FRAMEINTERVALS, &iv) == 0; iv.index++) {
        if (iv.type == V4L2_FRMIVAL_TYPE_DISCRETE) {
            printf(" %u/%u", iv.discrete.numerator, iv.discrete.denominator);
        } else {
            printf(" %u/%u..%u/%u", iv.stepwise.min.numerator, iv.stepwise.min.denominator,
                   iv.stepwise.max.numerator, iv.stepwise.max.denominator);
            iv.index++;
            break;
        }
    }
    if (iv.index == 0)
        printf(" (ENUM_FRAMEINTERVALS: %s)", strerror(errno));
    printf(" s\n");
}

/* Writes a one-line description of the frame sizes of pix into out. */
static void describe_sizes(unsigned int pix, char *out, size_t n)
{
    struct v4l2_frmsizeenum fs;
    size_t used = 0;
    out[0] = 0;
    memset(&fs, 0, sizeof fs);
    fs.pixel_format = pix;
    for (fs.index = 0; used < n && xioctl(VIDIOC_ENUM_FRAMESIZES, &fs) == 0; fs.index++) {
        if (fs.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
            used += snprintf(out + used, n - used, "%s%ux%u", fs.index ? " " : "discrete ",
                             fs.discrete.width, fs.discrete.height);
        } else {
            snprintf(out, n, "%s %ux%u .. %ux%u step %ux%u",
                     fs.type == V4L2_FRMSIZE_TYPE_CONTINUOUS ? "continuous" : "stepwise",
                     fs.stepwise.min_width, fs.stepwise.min_height, fs.stepwise.max_width,
                     fs.stepwise.max_height, fs.stepwise.step_width, fs.stepwise.step_height);
            return;
        }
    }
    if (fs.index == 0)
        snprintf(out, n, "(ENUM_FRAMESIZES: %s)", strerror(errno));
}

static void print_discrete_intervals(unsigned int pix)
{
    struct v4l2_frmsizeenum fs;
    memset(&fs, 0, sizeof fs);
    fs.pixel_format = pix;
    for (fs.index = 0; xioctl(VIDIOC_ENUM_FRAMESIZES, &fs) == 0; fs.index++) {
        if (fs.type != V4L2_FRMSIZE_TYPE_DISCRETE)
            return;
        printf("        %ux%u", fs.discrete.width, fs.discrete.height);
        print_intervals(pix, fs.discrete.width, fs.discrete.height);
    }
}

static void print_fmt(const char *what)
{
    struct v4l2_format f;
    char b[8];
    memset(&f, 0, sizeof f);
    f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(VIDIOC_G_FMT, &f) < 0) {
        printf("    %s: G_FMT failed: %s\n", what, strerror(errno));
        return;
    }
    printf("    %s: %ux%u %s bytesperline=%u sizeimage=%u field=%u colorspace=%u\n", what,
           f.fmt.pix.width, f.fmt.pix.height, fourcc(f.fmt.pix.pixelformat, b),
           f.fmt.pix.bytesperline, f.fmt.pix.sizeimage, f.fmt.pix.field, f.fmt.pix.colorspace);
}

static int get_sel(unsigned int target, struct v4l2_rect *r)
{
    struct v4l2_selection s;
    memset(&s, 0, sizeof s);
    s.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    s.target = target;
    if (xioctl(VIDIOC_G_SELECTION, &s) < 0)
        return -errno;
    *r = s.r;
    return 0;
}

static void print_selection(void)
{
    static const struct { unsigned int t; const char *n; } tg[] = {
        { V4L2_SEL_TGT_CROP, "CROP" },
        { V4L2_SEL_TGT_CROP_DEFAULT, "CROP_DEFAULT" },
        { V4L2_SEL_TGT_CROP_BOUNDS, "CROP_BOUNDS" },
        { V4L2_SEL_TGT_COMPOSE, "COMPOSE" },
        { V4L2_SEL_TGT_COMPOSE_BOUNDS, "COMPOSE_BOUNDS" },
    };
    struct v4l2_rect r, bounds;
    int have_bounds = 0;
    for (unsigned int i = 0; i < sizeof tg / sizeof tg[0]; i++) {
        int e = get_sel(tg[i].t, &r);
        if (e)
            printf("    G_SELECTION %s: error %s\n", tg[i].n, strerror(-e));
        else
            printf("    G_SELECTION %s: %ux%u at (%d,%d)\n", tg[i].n, r.width, r.height, r.left, r.top);
        if (!e && tg[i].t == V4L2_SEL_TGT_CROP_BOUNDS) {
            bounds = r;
            have_bounds = 1;
        }
    }
    if (!have_bounds)
        return;
    struct v4l2_selection s;
    memset(&s, 0, sizeof s);
    s.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    s.target = V4L2_SEL_TGT_CROP;
    s.r.left = bounds.left + (int)bounds.width / 4;
    s.r.top = bounds.top + (int)bounds.height / 4;
    s.r.width = bounds.width / 2;
    s.r.height = bounds.height / 2;
    printf("    S_SELECTION CROP request %ux%u at (%d,%d): ", s.r.width, s.r.height, s.r.left, s.r.top);
    if (xioctl(VIDIOC_S_SELECTION, &s) < 0) {
        printf("error %s\n", strerror(errno));
        return;
    }
    printf("got %ux%u at (%d,%d)\n", s.r.width, s.r.height, s.r.left, s.r.top);
    if (get_sel(V4L2_SEL_TGT_CROP, &r) == 0)
        printf("    G_SELECTION CROP after set: %ux%u at (%d,%d)\n", r.width, r.height, r.left, r.top);
    if (get_sel(V4L2_SEL_TGT_COMPOSE, &r) == 0)
        printf("    G_SELECTION COMPOSE after set: %ux%u at (%d,%d)\n", r.width, r.height, r.left, r.top);
    print_fmt("format after crop");
    /* odd, unaligned request: shows the driver's rounding */
    s.r.left = 101; s.r.top = 53; s.r.width = 333; s.r.height = 211;
    printf("    S_SELECTION CROP request 333x211 at (101,53): ");
    if (xioctl(VIDIOC_S_SELECTION, &s) < 0)
        printf("error %s\n", strerror(errno));
    else
        printf("got %ux%u at (%d,%d)\n", s.r.width, s.r.height, s.r.left, s.r.top);
    print_fmt("format after odd crop");
    /* restore the default crop */
    if (get_sel(V4L2_SEL_TGT_CROP_DEFAULT, &r) == 0) {
        s.r = r;
        xioctl(VIDIOC_S_SELECTION, &s);
    }
}

static void print_dv(void)
{
    struct v4l2_dv_timings t;
    memset(&t, 0, sizeof t);
    if (xioctl(VIDIOC_G_DV_TIMINGS, &t) == 0)
        printf("    DV timings: %ux%u%s pixelclock=%llu\n", t.bt.width, t.bt.height,
               t.bt.interlaced ? "i" : "p", (unsigned long long)t.bt.pixelclock);
    struct v4l2_enum_dv_timings e;
    memset(&e, 0, sizeof e);
    for (e.index = 0; xioctl(VIDIOC_ENUM_DV_TIMINGS, &e) == 0; e.index++)
        ;
    if (e.index)
        printf("    ENUM_DV_TIMINGS: %u timings\n", e.index);
}

static void probe_input(void)
{
    struct v4l2_fmtdesc d;
    char b[8];
    print_fmt("current format");
    memset(&d, 0, sizeof d);
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    char sizes[1024], prev[1024] = "";
    printf("    formats (ENUM_FMT), frame sizes (ENUM_FRAMESIZES) printed when they change:\n");
    for (d.index = 0; xioctl(VIDIOC_ENUM_FMT, &d) == 0; d.index++) {
        describe_sizes(d.pixelformat, sizes, sizeof sizes);
        printf("      %2u %-7s %-28s%s", d.index, fourcc(d.pixelformat, b), (char *)d.description,
               (d.flags & V4L2_FMT_FLAG_COMPRESSED) ? " (compressed)" : "");
        if (strcmp(sizes, prev) != 0)
            printf(" sizes: %s", sizes);
        printf("\n");
        if (d.index == 0)
            print_discrete_intervals(d.pixelformat);
        strcpy(prev, sizes);
    }
    print_selection();
    print_dv();
}

static void print_controls(void)
{
    struct v4l2_queryctrl q;
    memset(&q, 0, sizeof q);
    q.id = V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND;
    printf("controls:\n");
    while (xioctl(VIDIOC_QUERYCTRL, &q) == 0) {
        if (q.type == V4L2_CTRL_TYPE_CTRL_CLASS)
            printf("  [%s]\n", (char *)q.name);
        else
            printf("    0x%08x %-32s type=%u min=%d max=%d step=%d default=%d%s\n", q.id,
                   (char *)q.name, q.type, q.minimum, q.maximum, q.step, q.default_value,
                   (q.flags & V4L2_CTRL_FLAG_DISABLED) ? " disabled" : "");
        q.id |= V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND;
    }
}

static int capture(void)
{
    struct v4l2_requestbuffers rb;
    struct v4l2_buffer buf;
    void *maps[4];
    size_t lens[4];
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;

    print_fmt("capture format");
    memset(&rb, 0, sizeof rb);
    rb.count = 4;
    rb.type = type;
    rb.memory = V4L2_MEMORY_MMAP;
    if (xioctl(VIDIOC_REQBUFS, &rb) < 0 || rb.count < 2 || rb.count > 4) {
        printf("  REQBUFS failed: %s (count %u)\n", strerror(errno), rb.count);
        return -1;
    }
    for (unsigned int i = 0; i < rb.count; i++) {
        memset(&buf, 0, sizeof buf);
        buf.type = type;
        buf.memory = V4L2_MEMORY_MMAP;
        buf.index = i;
        if (xioctl(VIDIOC_QUERYBUF, &buf) < 0)
            return printf("  QUERYBUF: %s\n", strerror(errno)), -1;
        lens[i] = buf.length;
        maps[i] = mmap(NULL, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, buf.m.offset);
        if (maps[i] == MAP_FAILED)
            return printf("  mmap: %s\n", strerror(errno)), -1;
        if (xioctl(VIDIOC_QBUF, &buf) < 0)
            return printf("  QBUF: %s\n", strerror(errno)), -1;
    }
    if (xioctl(VIDIOC_STREAMON, &type) < 0)
        return printf("  STREAMON: %s\n", strerror(errno)), -1;
    int got = 0;
    for (int n = 0; n < 3; n++) {
        struct pollfd p = { .fd = fd, .events = POLLIN };
        if (poll(&p, 1, 10000) <= 0) {
            printf("  frame %d: poll timeout/error\n", n);
            break;
        }
        memset(&buf, 0, sizeof buf);
        buf.type = type;
        buf.memory = V4L2_MEMORY_MMAP;
        if (xioctl(VIDIOC_DQBUF, &buf) < 0) {
            printf("  DQBUF: %s\n", strerror(errno));
            break;
        }
        const unsigned char *px = maps[buf.index];
        unsigned long sum = 0;
        for (unsigned int i = 0; i < buf.bytesused; i += 4096)
            sum += px[i];
        printf("  frame %d: buffer %u bytesused=%u sequence=%u ts=%ld.%06ld sample-sum=%lu\n", n,
               buf.index, buf.bytesused, buf.sequence, (long)buf.timestamp.tv_sec,
               (long)buf.timestamp.tv_usec, sum);
        got++;
        xioctl(VIDIOC_QBUF, &buf);
    }
    xioctl(VIDIOC_STREAMOFF, &type);
    for (unsigned int i = 0; i < rb.count; i++)
        munmap(maps[i], lens[i]);
    rb.count = 0;
    xioctl(VIDIOC_REQBUFS, &rb);
    return got == 3 ? 0 : -1;
}

int main(int argc, char **argv)
{
    const char *dev = argc > 1 ? argv[1] : "/dev/video0";
    struct v4l2_capability cap;
    fd = open(dev, O_RDWR);
    if (fd < 0) {
        fprintf(stderr, "v4l2-probe: open %s: %s\n", dev, strerror(errno));
        return 1;
    }
    memset(&cap, 0, sizeof cap);
    if (xioctl(VIDIOC_QUERYCAP, &cap) < 0) {
        fprintf(stderr, "v4l2-probe: QUERYCAP: %s\n", strerror(errno));
        return 1;
    }
    printf("device %s: driver=%s card='%s' bus_info=%s version=%u.%u.%u\n", dev, (char *)cap.driver,
           (char *)cap.card, (char *)cap.bus_info, cap.version >> 16, (cap.version >> 8) & 0xff,
           cap.version & 0xff);
    printf("  capabilities=0x%08x device_caps=0x%08x%s%s%s%s\n", cap.capabilities, cap.device_caps,
           (cap.device_caps & V4L2_CAP_VIDEO_CAPTURE) ? " VIDEO_CAPTURE" : "",
           (cap.device_caps & V4L2_CAP_VIDEO_CAPTURE_MPLANE) ? " VIDEO_CAPTURE_MPLANE" : "",
           (cap.device_caps & V4L2_CAP_STREAMING) ? " STREAMING" : "",
           (cap.device_caps & V4L2_CAP_READWRITE) ? " READWRITE" : "");

    struct v4l2_input in;
    memset(&in, 0, sizeof in);
    for (in.index = 0; xioctl(VIDIOC_ENUMINPUT, &in) == 0; in.index++) {
        unsigned int idx = in.index;
        printf("input %u: '%s' type=%u capabilities=0x%x%s\n", idx, (char *)in.name, in.type,
               in.capabilities, (in.capabilities & V4L2_IN_CAP_DV_TIMINGS) ? " (DV timings)" : "");
        int i = (int)idx;
        if (xioctl(VIDIOC_S_INPUT, &i) < 0) {
            printf("    S_INPUT: %s\n", strerror(errno));
        } else {
            probe_input();
        }
        memset(&in, 0, sizeof in);
        in.index = idx;
    }
    int zero = 0;
    xioctl(VIDIOC_S_INPUT, &zero);
    print_controls();
    printf("capture on input 0, default format:\n");
    int rc = capture();
    /* hardware ROI: crop 640x360 at (320,180) of the 1280x720 source, no scaling */
    struct v4l2_selection sel;
    memset(&sel, 0, sizeof sel);
    sel.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    sel.target = V4L2_SEL_TGT_CROP;
    sel.r.left = 320;
    sel.r.top = 180;
    sel.r.width = 640;
    sel.r.height = 360;
    if (xioctl(VIDIOC_S_SELECTION, &sel) == 0) {
        struct v4l2_format f;
        memset(&f, 0, sizeof f);
        f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        xioctl(VIDIOC_G_FMT, &f);
        f.fmt.pix.width = sel.r.width;
        f.fmt.pix.height = sel.r.height;
        f.fmt.pix.bytesperline = 0; /* else vivid keeps the old (padded) line length */
        f.fmt.pix.sizeimage = 0;
        if (xioctl(VIDIOC_S_FMT, &f) < 0)
            printf("  S_FMT %ux%u: %s\n", sel.r.width, sel.r.height, strerror(errno));
        struct v4l2_rect r;
        if (get_sel(V4L2_SEL_TGT_CROP, &r) == 0)
            printf("capture on input 0 with crop %ux%u at (%d,%d) (S_SELECTION then S_FMT):\n",
                   r.width, r.height, r.left, r.top);
        if (capture() < 0)
            rc = -1;
    } else {
        printf("crop capture skipped: S_SELECTION: %s\n", strerror(errno));
    }
    printf("v4l2-probe: capture %s\n", rc == 0 ? "ok" : "FAILED");
    close(fd);
    return rc == 0 ? 0 : 1;
}
