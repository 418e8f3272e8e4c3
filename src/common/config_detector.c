/* config_detector: the section of duet-detector (vision/detector.h, models/README.md).
 * Optional: the defaults are the committed model's (full 640x480 frame at scale 1).
 * Rows: config_schema.h. */
#include "common/config_schema.h"

static const cfg_key_t k_detector[] = {
    O_FILE("detector.model", detector.model, "models/duet-obb-640x480.onnx"),
    O_INT("detector.input_width", detector.input_width, 32, 4096, "px", 640),
    O_INT("detector.input_height", detector.input_height, 32, 4096, "px", 480),
    O_FILE("detector.model2", detector.model2, ""),
    O_INT("detector.input2_width", detector.input2_width, 32, 4096, "px", 512),
    O_INT("detector.input2_height", detector.input2_height, 32, 4096, "px", 384),
    O_DBL("detector.model2_min_px", detector.min2_px, 0.0, 4096.0, "px", 28.0),
    O_FILE("detector.model3", detector.model3, ""),
    O_INT("detector.input3_width", detector.input3_width, 32, 4096, "px", 256),
    O_INT("detector.input3_height", detector.input3_height, 32, 4096, "px", 192),
    O_DBL("detector.model3_min_px", detector.min3_px, 0.0, 4096.0, "px", 42.0),
    O_INT("detector.roi_x", detector.roi_x, 0, 4096, "px", 0),
    O_INT("detector.roi_y", detector.roi_y, 0, 4096, "px", 0),
    O_INT("detector.roi_w", detector.roi_w, 0, 4096, "px", 0),
    O_INT("detector.roi_h", detector.roi_h, 0, 4096, "px", 0),
    O_DBL("detector.score_bolt", detector.score[0], 0.0, 1.0, "", 0.5),
    O_DBL("detector.score_nut", detector.score[1], 0.0, 1.0, "", 0.5),
    O_DBL("detector.score_reference", detector.score[2], 0.0, 1.0, "", 0.5),
    O_DBL("detector.nms_iou", detector.nms_iou, 0.0, 1.0, "", 0.3),
    O_INT("detector.max_detections", detector.max_detections, 1, 256, "", 64),
    O_INT("detector.threads", detector.threads, 1, 64, "", 2),
    O_ENUM("detector.source", detector.source, "lcm|images|video|v4l2", 0),
    O_FILE("detector.source_path", detector.source_path, ""),
    O_FILE("detector.depth_path", detector.depth_path, ""),
    O_DBL("detector.file_rate_hz", detector.file_rate_hz, 0.0, 1000.0, "Hz", 10.0),
    O_BOOL("detector.loop", detector.loop, 0),
    O_BOOL("detector.refine", detector.refine, 1),
};
CFG_SECTION(config_section_detector, "vision", k_detector, NULL);
