/* codec: see codec.h. */
#include "render/codec.h"

#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jpeglib.h>
#include <png.h>

/* ---- JPEG (libjpeg) ------------------------------------------------------ */
typedef struct {
    struct jpeg_error_mgr mgr;
    jmp_buf jb;
} jerr_t;

static void jpeg_fail(j_common_ptr ci)
{
    jerr_t *e = (jerr_t *)ci->err;
    longjmp(e->jb, 1);
}

static void jpeg_quiet(j_common_ptr ci, int level)
{
    (void)ci;
    (void)level;
}

int codec_jpeg_encode(const uint8_t *rgb, int w, int h, int quality, uint8_t **buf, size_t *cap,
                    size_t *len)
{
    struct jpeg_compress_struct ci;
    jerr_t err;
    unsigned char *out = NULL;
    unsigned long outlen = 0;
    ci.err = jpeg_std_error(&err.mgr);
    err.mgr.error_exit = jpeg_fail;
    err.mgr.emit_message = jpeg_quiet;
    if (setjmp(err.jb)) {
        jpeg_destroy_compress(&ci);
        free(out);
        return -1;
    }
    jpeg_create_compress(&ci);
    jpeg_mem_dest(&ci, &out, &outlen);
    ci.image_width = (JDIMENSION)w;
    ci.image_height = (JDIMENSION)h;
    ci.input_components = 3;
    ci.in_color_space = JCS_RGB;
    jpeg_set_defaults(&ci);
    jpeg_set_quality(&ci, quality, TRUE);
    /* Full-resolution chroma (4:4:4): with libjpeg's default 4:2:0 the colour of an
     * 8-pixel M6 nut bleeds into the table around it, and the detector, trained on
     * lossless frames, lost most small nuts (eval through this encoder at quality 85:
     * nut AP50 0.92 with 4:2:0, 0.99 with 4:4:4). */
    for (int k = 0; k < ci.num_components; k++)
        ci.comp_info[k].h_samp_factor = ci.comp_info[k].v_samp_factor = 1;
    ci.dct_method = JDCT_IFAST;
    jpeg_start_compress(&ci, TRUE);
    while (ci.next_scanline < ci.image_height) {
        JSAMPROW row = (JSAMPROW)(rgb + (size_t)ci.next_scanline * (size_t)w * 3);
        jpeg_write_scanlines(&ci, &row, 1);
    }
    jpeg_finish_compress(&ci);
    jpeg_destroy_compress(&ci);
    if (outlen > *cap) {
        uint8_t *nb = realloc(*buf, outlen);
        if (!nb) {
            free(out);
            return -1;
        }
        *buf = nb;
        *cap = outlen;
    }
    memcpy(*buf, out, outlen);
    *len = outlen;
    free(out);
    return 0;
}

int codec_jpeg_decode(const uint8_t *buf, size_t len, int w, int h, uint8_t *rgb)
{
    struct jpeg_decompress_struct ci;
    jerr_t err;
    ci.err = jpeg_std_error(&err.mgr);
    err.mgr.error_exit = jpeg_fail;
    err.mgr.emit_message = jpeg_quiet;
    if (setjmp(err.jb)) {
        jpeg_destroy_decompress(&ci);
        return -1;
    }
    jpeg_create_decompress(&ci);
    jpeg_mem_src(&ci, (const unsigned char *)buf, (unsigned long)len);
    if (jpeg_read_header(&ci, TRUE) != JPEG_HEADER_OK || (int)ci.image_width != w || (int)ci.image_height != h) {
        jpeg_destroy_decompress(&ci);
        return -1;
    }
    ci.out_color_space = JCS_RGB;
    jpeg_start_decompress(&ci);
    while (ci.output_scanline < ci.output_height) {
        JSAMPROW row = (JSAMPROW)(rgb + (size_t)ci.output_scanline * (size_t)w * 3);
        jpeg_read_scanlines(&ci, &row, 1);
    }
    jpeg_finish_decompress(&ci);
    jpeg_destroy_decompress(&ci);
    return 0;
}

/* ---- PNG (libpng) -------------------------------------------------------- */
typedef struct {
    uint8_t **buf;
    size_t *cap;
    size_t len;
    int oom;
} pngw_t;

static void png_write_mem(png_structp png, png_bytep data, png_size_t n)
{
    pngw_t *m = png_get_io_ptr(png);
    if (m->oom)
        return;
    if (m->len + n > *m->cap) {
        size_t nc = (*m->cap ? *m->cap : 65536);
        while (nc < m->len + n)
            nc *= 2;
        uint8_t *nb = realloc(*m->buf, nc);
        if (!nb) {
            m->oom = 1;
            return;
        }
        *m->buf = nb;
        *m->cap = nc;
    }
    memcpy(*m->buf + m->len, data, n);
    m->len += n;
}

static void png_flush_mem(png_structp png) { (void)png; }

static void png_err(png_structp png, png_const_charp msg)
{
    (void)msg;
    png_longjmp(png, 1);
}

static void png_warn(png_structp png, png_const_charp msg)
{
    (void)png;
    (void)msg;
}

int codec_png16_encode(const uint16_t *v, int w, int h, int level, uint8_t **buf, size_t *cap, size_t *len)
{
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, png_err, png_warn);
    if (!png)
        return -1;
    png_infop info = png_create_info_struct(png);
    if (!info) {
        png_destroy_write_struct(&png, NULL);
        return -1;
    }
    pngw_t m = { buf, cap, 0, 0 };
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        return -1;
    }
    png_set_write_fn(png, &m, png_write_mem, png_flush_mem);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, 16, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    /* Level 1 and the Up filter: depth is smooth, so this is both fast and small. */
    png_set_compression_level(png, level);
    png_set_filter(png, 0, PNG_FILTER_UP);
    png_write_info(png, info);
    png_set_swap(png); /* host little-endian samples -> PNG big-endian */
    for (int y = 0; y < h; y++)
        png_write_row(png, (png_const_bytep)(v + (size_t)y * (size_t)w));
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    if (m.oom)
        return -1;
    *len = m.len;
    return 0;
}

typedef struct {
    const uint8_t *p;
    size_t n, off;
} pngr_t;

static void png_read_mem(png_structp png, png_bytep data, png_size_t n)
{
    pngr_t *r = png_get_io_ptr(png);
    if (r->off + n > r->n)
        png_error(png, "truncated");
    memcpy(data, r->p + r->off, n);
    r->off += n;
}

int codec_png16_decode(const uint8_t *buf, size_t len, int w, int h, uint16_t *v)
{
    png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, NULL, png_err, png_warn);
    if (!png)
        return -1;
    png_infop info = png_create_info_struct(png);
    if (!info) {
        png_destroy_read_struct(&png, NULL, NULL);
        return -1;
    }
    pngr_t r = { buf, len, 0 };
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_read_struct(&png, &info, NULL);
        return -1;
    }
    png_set_read_fn(png, &r, png_read_mem);
    png_read_info(png, info);
    if ((int)png_get_image_width(png, info) != w || (int)png_get_image_height(png, info) != h ||
        png_get_bit_depth(png, info) != 16 || png_get_color_type(png, info) != PNG_COLOR_TYPE_GRAY) {
        png_destroy_read_struct(&png, &info, NULL);
        return -1;
    }
    png_set_swap(png);
    for (int y = 0; y < h; y++)
        png_read_row(png, (png_bytep)(v + (size_t)y * (size_t)w), NULL);
    png_read_end(png, NULL);
    png_destroy_read_struct(&png, &info, NULL);
    return 0;
}
