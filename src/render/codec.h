/* codec: the CAMERA payload codecs: what duet-sim sends (sim/camera.h) and what the
 * tools that must see the same bytes use (eval-vision --jpeg, bench_vision). Colour
 * as baseline JPEG (libjpeg, 4:4:4), depth as 16-bit greyscale PNG (libpng + zlib:
 * lossless, big-endian samples as PNG stores them, decodable with OpenCV's
 * imdecode(IMREAD_UNCHANGED) or libpng). No allocation besides the output buffers,
 * which the caller owns. Thread-safe (no shared state).
 */
#ifndef DUET_RENDER_CODEC_H
#define DUET_RENDER_CODEC_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Encoders: rgb is w*h*3 RGB; v is w*h samples. *buf is grown with realloc as needed
 * (*cap bytes); the caller frees it. Return 0 and *len, or -1. quality 1..100. */
int codec_jpeg_encode(const uint8_t *rgb, int w, int h, int quality, uint8_t **buf, size_t *cap, size_t *len);
int codec_png16_encode(const uint16_t *v, int w, int h, int level, uint8_t **buf, size_t *cap, size_t *len);
/* Decoders into caller buffers of w*h*3 / w*h. Return 0 or -1 (corrupt data, or a
 * size other than w x h). */
int codec_jpeg_decode(const uint8_t *buf, size_t len, int w, int h, uint8_t *rgb);
int codec_png16_decode(const uint8_t *buf, size_t len, int w, int h, uint16_t *v);

#ifdef __cplusplus
}
#endif

#endif
