/* Robot-side application: see firmware.h and PROTOCOL.md. */
#include <string.h>
#include "firmware.h"

#define FW_TICK_S (FW_TICK_MS / 1000.0f)

void fw_default_config(fw_config_t *config)
{
    config->addr = 0;
    config->cmd_timeout_ms = FW_CMD_TIMEOUT_MS;
    config->kp_pct_per_mm_s = FW_KP_PCT_PER_MM_S;
    config->ki_pct_per_mm = FW_KI_PCT_PER_MM;
    config->duty_limit_pct = FW_DUTY_LIMIT_PCT;
    config->mm_per_count = FW_MM_PER_COUNT;
}

void fw_init_config(fw_state_t *fw, hal_t *hal, const fw_config_t *config)
{
    int wheel;
    memset(fw, 0, sizeof *fw);
    fw->hal = hal;
    fw->config = *config;
    if (fw->config.duty_limit_pct > HAL_DUTY_MAX_PCT)
        fw->config.duty_limit_pct = HAL_DUTY_MAX_PCT;
    proto_init(&fw->parser);
    for (wheel = 0; wheel < HAL_WHEELS; wheel++)
        pi_init(&fw->pi[wheel], config->kp_pct_per_mm_s, config->ki_pct_per_mm,
                fw->config.duty_limit_pct);
    /* No command yet: the failsafe holds the wheels until the first one. */
    fw->failsafe = 1;
    fw->running = 1;
}

void fw_init(fw_state_t *fw, hal_t *hal, uint8_t addr, uint32_t cmd_timeout_ms)
{
    fw_config_t config;
    fw_default_config(&config);
    config.addr = addr;
    config.cmd_timeout_ms = cmd_timeout_ms;
    fw_init_config(fw, hal, &config);
}

typedef struct feed_sink {
    fw_state_t *fw;
    fw_command_t *out;
    size_t max_out, written;
} feed_sink_t;

/* Whether this exit entry is the second of a pair: the same entry as the armed one, in
 * the frame with the next SEQ, within FW_EXIT_CONFIRM_MS. */
static int exit_confirms(const fw_state_t *fw, uint8_t seq, const proto_entry_t *entry)
{
    return fw->exit_armed && seq == (uint8_t)(fw->exit_seq + 1u)
        && entry->ctrl == fw->exit_entry.ctrl && entry->vl == fw->exit_entry.vl
        && entry->vr == fw->exit_entry.vr
        && hal_clock_ms(fw->hal) - fw->exit_ms <= FW_EXIT_CONFIRM_MS;
}

static void act_on_frame(fw_state_t *fw, const proto_frame_t *frame)
{
    unsigned i;
    for (i = 0; i < frame->count; i++) {
        const proto_entry_t *entry = &frame->entries[i];
        uint8_t mode;
        if (entry->addr != fw->config.addr)
            continue;
        mode = entry->ctrl & PROTO_CTRL_MODE_MASK;
        if (mode == PROTO_RESERVED) {
            fw->bad_ctrl++;
            return;
        }
        if (mode == PROTO_EXIT && !exit_confirms(fw, frame->seq, entry)) {
            /* The first of a pair, or a lone (maybe corrupted) exit: hold the wheels,
             * keep the program running, and wait for the second. */
            fw->exit_armed = 1;
            fw->exit_seq = frame->seq;
            fw->exit_entry = *entry;
            fw->exit_ms = hal_clock_ms(fw->hal);
            fw->exit_unconfirmed++;
            mode = PROTO_STOP;
        } else {
            fw->exit_armed = 0;
        }
        fw->pending_mode = mode;
        fw->pending_vl_mm_s = proto_velocity_mm_s(entry->ctrl, entry->vl);
        fw->pending_vr_mm_s = proto_velocity_mm_s(entry->ctrl, entry->vr);
        fw->last_cmd_ms = hal_clock_ms(fw->hal);
        fw->have_cmd = 1;
        fw->commands_ok++;
        /* Published last, so the tick never sees half a command. */
        fw->pending_ready = 1;
        return;
    }
    fw->no_entry_for_me++;
}

static void on_frame(const proto_frame_t *frame, void *context)
{
    feed_sink_t *sink = context;
    unsigned i;
    act_on_frame(sink->fw, frame);
    if (!sink->out)
        return;
    for (i = 0; i < frame->count; i++) {
        fw_command_t *command;
        if (sink->written == sink->max_out) {
            sink->fw->feed_overflow++;
            continue;
        }
        command = &sink->out[sink->written++];
        command->id = frame->entries[i].addr;
        command->seq = frame->seq;
        command->mode = frame->entries[i].ctrl & PROTO_CTRL_MODE_MASK;
        command->vl_mm_s = proto_velocity_mm_s(frame->entries[i].ctrl, frame->entries[i].vl);
        command->vr_mm_s = proto_velocity_mm_s(frame->entries[i].ctrl, frame->entries[i].vr);
    }
}

size_t fw_feed(fw_state_t *fw, const uint8_t *data, size_t n, fw_command_t *out, size_t max_out)
{
    feed_sink_t sink;
    size_t i;
    sink.fw = fw;
    sink.out = out;
    sink.max_out = max_out;
    sink.written = 0;
    /* After exit the program no longer reads the serial port (thesis 3.6.2). */
    if (!fw->running)
        return 0;
    if (n > 0)
        fw->ticks_since_rx = 0;
    for (i = 0; i < n; i++)
        proto_push(&fw->parser, data[i], on_frame, &sink);
    return sink.written;
}

size_t fw_rx_idle(fw_state_t *fw, fw_command_t *out, size_t max_out)
{
    feed_sink_t sink;
    sink.fw = fw;
    sink.out = out;
    sink.max_out = max_out;
    sink.written = 0;
    if (fw->running)
        proto_flush(&fw->parser, on_frame, &sink);
    return sink.written;
}

void fw_rx_byte(fw_state_t *fw, uint8_t byte)
{
    fw_feed(fw, &byte, 1, NULL, 0);
}

void fw_check_rx_idle(fw_state_t *fw)
{
    if (fw->ticks_since_rx >= FW_RX_IDLE_TICKS && proto_in_frame(&fw->parser))
        fw_rx_idle(fw, NULL, 0);
}

void fw_poll_serial(fw_state_t *fw)
{
    uint8_t byte;
    while (fw->running && hal_serial_read(fw->hal, &byte))
        fw_rx_byte(fw, byte);
    fw_check_rx_idle(fw);
}

static void reset_integrators(fw_state_t *fw)
{
    pi_reset(&fw->pi[HAL_LEFT]);
    pi_reset(&fw->pi[HAL_RIGHT]);
}

static void measure_speeds(fw_state_t *fw)
{
    int wheel;
    for (wheel = 0; wheel < HAL_WHEELS; wheel++) {
        int32_t count = hal_encoder_read(fw->hal, wheel);
        /* Unsigned difference survives the counter wrapping. */
        int32_t delta = (int32_t)((uint32_t)count - (uint32_t)fw->last_count[wheel]);
        fw->measured_mm_s[wheel] = fw->have_counts
            ? (float)delta * fw->config.mm_per_count / FW_TICK_S : 0.0f;
        fw->last_count[wheel] = count;
    }
    fw->have_counts = 1;
}

static void exit_program(fw_state_t *fw)
{
    fw->running = 0;
    fw->ref_mm_s[HAL_LEFT] = fw->ref_mm_s[HAL_RIGHT] = 0.0f;
    fw->duty_pct[HAL_LEFT] = fw->duty_pct[HAL_RIGHT] = 0;
    reset_integrators(fw);
    hal_motor_release(fw->hal);
    hal_timer_detach(fw->hal);
}

/* Take the command the serial side published, if any. Returns 0 after exit. */
static int take_pending_command(fw_state_t *fw)
{
    if (!fw->pending_ready)
        return 1;
    fw->pending_ready = 0;
    switch (fw->pending_mode) {
    case PROTO_EXIT:
        exit_program(fw);
        return 0;
    case PROTO_STOP:
        fw->ref_mm_s[HAL_LEFT] = fw->ref_mm_s[HAL_RIGHT] = 0.0f;
        reset_integrators(fw);
        return 1;
    default:
        fw->ref_mm_s[HAL_LEFT] = fw->pending_vl_mm_s;
        fw->ref_mm_s[HAL_RIGHT] = fw->pending_vr_mm_s;
        return 1;
    }
}

static void apply_failsafe(fw_state_t *fw)
{
    uint32_t age_ms = hal_clock_ms(fw->hal) - fw->last_cmd_ms;
    int expired = !fw->have_cmd || age_ms >= fw->config.cmd_timeout_ms;
    if (expired) {
        if (!fw->failsafe)
            reset_integrators(fw);
        fw->ref_mm_s[HAL_LEFT] = fw->ref_mm_s[HAL_RIGHT] = 0.0f;
    }
    fw->failsafe = (uint8_t)expired;
}

static int round_duty(float duty_pct)
{
    return duty_pct >= 0.0f ? (int)(duty_pct + 0.5f) : -(int)(-duty_pct + 0.5f);
}

static void control_wheels(fw_state_t *fw)
{
    int wheel;
    for (wheel = 0; wheel < HAL_WHEELS; wheel++) {
        float ref = fw->ref_mm_s[wheel];
        float measured = fw->measured_mm_s[wheel];
        if (ref == 0.0f && measured == 0.0f) {
            /* At rest and told to stay: no drive and no integral creeping up. */
            pi_reset(&fw->pi[wheel]);
            fw->duty_pct[wheel] = 0;
        } else {
            fw->duty_pct[wheel] = round_duty(pi_step(&fw->pi[wheel], ref - measured, FW_TICK_S));
        }
        hal_motor_drive(fw->hal, wheel, fw->duty_pct[wheel]);
    }
}

void fw_tick_10ms(fw_state_t *fw)
{
    if (!fw->running)
        return;
    /* The parser belongs to the serial side; the tick only counts the silence. */
    if (fw->ticks_since_rx < FW_RX_IDLE_TICKS)
        fw->ticks_since_rx++;
    measure_speeds(fw);
    if (!take_pending_command(fw))
        return;
    apply_failsafe(fw);
    control_wheels(fw);
}

void fw_tick_callback(void *fw)
{
    fw_tick_10ms(fw);
}

float fw_ref_mm_s(const fw_state_t *fw, int wheel)
{
    return fw->ref_mm_s[wheel];
}

float fw_measured_mm_s(const fw_state_t *fw, int wheel)
{
    return fw->measured_mm_s[wheel];
}

int fw_duty_pct(const fw_state_t *fw, int wheel)
{
    return fw->duty_pct[wheel];
}

int fw_running(const fw_state_t *fw)
{
    return fw->running;
}

int fw_failsafe(const fw_state_t *fw)
{
    return fw->failsafe;
}

void fw_get_counters(const fw_state_t *fw, fw_counters_t *out)
{
    out->frames_ok = fw->parser.counters.frames_ok;
    out->bad_crc = fw->parser.counters.bad_crc;
    out->bad_length = fw->parser.counters.bad_length;
    out->truncated = fw->parser.counters.truncated;
    out->bytes_skipped = fw->parser.counters.bytes_skipped;
    out->no_entry_for_me = fw->no_entry_for_me;
    out->bad_ctrl = fw->bad_ctrl;
    out->commands_ok = fw->commands_ok;
    out->exit_unconfirmed = fw->exit_unconfirmed;
    out->feed_overflow = fw->feed_overflow;
}
