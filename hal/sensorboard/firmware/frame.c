/* AVIS-II sensor-board frame encoder: see frame.h. */
#include "frame.h"

uint16_t avis_crc16_ccitt(const uint8_t *data, uint16_t len) {
    uint16_t crc = 0xFFFF;
    for (uint16_t i = 0; i < len; i++) {
        crc ^= (uint16_t)data[i] << 8;
        for (uint8_t bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

static uint8_t put_u16(uint8_t *out, uint8_t at, uint16_t value) {
    out[at] = (uint8_t)(value & 0xFF);
    out[at + 1] = (uint8_t)(value >> 8);
    return (uint8_t)(at + 2);
}

uint8_t avis_encode_frame(const avis_frame_t *frame, uint8_t out[AVIS_FRAME_LEN]) {
    uint8_t at = 0;
    out[at++] = 0xA5;
    out[at++] = 0x5A;
    out[at++] = AVIS_PAYLOAD_LEN;
    out[at++] = AVIS_FRAME_VERSION;
    at = put_u16(out, at, frame->seq);
    for (uint8_t i = 0; i < AVIS_N_IR; i++) {
        at = put_u16(out, at, frame->ir_mm[i]);
    }
    out[at++] = frame->steel & 0x03;
    at = put_u16(out, at, (uint16_t)frame->roll_mrad);
    out[at++] = frame->status;
    uint16_t crc = avis_crc16_ccitt(out + 2, (uint16_t)(at - 2));
    at = put_u16(out, at, crc);
    return at;
}
