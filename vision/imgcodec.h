/* imgcodec: decoding CAMERA (image_t) payloads, callable from C (the encoder is
 * duet-sim's, src/render/codec.h).
 *
 * Encodings (lcmtypes/image_t.lcm): colour COLOR_JPEG (what duet-sim sends; baseline
 * JPEG of RGB), COLOR_RGB8 / COLOR_BGR8 (raw, width*height*3 bytes, row-major);
 * depth DEPTH_Z16_PNG (16-bit greyscale PNG, the standard's big-endian samples) or
 * DEPTH_Z16 (raw little-endian uint16, width*height*2 bytes), in depth_scale units,
 * 0 = no depth. Implemented with OpenCV's codecs (vision/imgcodec.cpp); link with
 * $(LIB_VISION) and OpenCV (vision/module.mk, VISION_LDLIBS).
 */
#ifndef DUET_IMGCODEC_H
#define DUET_IMGCODEC_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "duet_image_t.h"

/* Decodes msg into bgr (w*h*3, BGR order) and depth (w*h, may be NULL) of the
 * message's size (w = msg->width, h = msg->height); depth is zero-filled when the
 * message has none. Returns 0, or -1 with a reason in why (may be NULL): unknown
 * encoding, corrupt payload, size mismatch. */
int imgcodec_decode(const duet_image_t *msg, uint8_t *bgr, uint16_t *depth, char *why, int why_len);

#ifdef __cplusplus
}
#include <string>
#include <opencv2/core.hpp>
/* C++: decodes into Mats (bgr CV_8UC3; depth CV_16UC1, or empty without depth). */
int imgcodec_decode_frame(const duet_image_t *msg, cv::Mat &bgr, cv::Mat &depth, std::string &why);
#endif

#endif
