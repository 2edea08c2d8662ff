/* EyeBot HAL and program entry (thesis 3.5, 3.6.2): the RoBIOS calls behind hal.h.
 *
 * Built with the RoBIOS cross toolchain (gcc68) for the M68332, never on the host;
 * names and argument conventions follow the RoBIOS library the thesis used.
 */
#include "eyebot.h"
#include "firmware.h"

/* RoBIOS timer interrupts run at 100 Hz; scale 1 gives the 10 ms PI period. */
#define ROBIOS_TIMER_SCALE_10MS 1
/* RoBIOS OSGetCount counts hundredths of a second. */
#define ROBIOS_MS_PER_COUNT 10
#define ROBOT_RADIO_PORT SERIAL2
#define ROBOT_ADDR 1

struct hal {
    MotorHandle motor[HAL_WHEELS];
    QuadHandle encoder[HAL_WHEELS];
    TimerHandle timer;
};

void hal_motor_drive(hal_t *hal, int wheel, int duty_pct)
{
    MOTORDrive(hal->motor[wheel], duty_pct);
}

void hal_motor_release(hal_t *hal)
{
    MOTORDrive(hal->motor[HAL_LEFT], 0);
    MOTORDrive(hal->motor[HAL_RIGHT], 0);
}

int32_t hal_encoder_read(hal_t *hal, int wheel)
{
    return QUADRead(hal->encoder[wheel]);
}

int hal_serial_read(hal_t *hal, uint8_t *byte)
{
    char c;
    (void)hal;
    if (OSCheckInRS232(ROBOT_RADIO_PORT) <= 0)
        return 0;
    if (OSRecvRS232(&c, ROBOT_RADIO_PORT) != 0)
        return 0;
    *byte = (uint8_t)c;
    return 1;
}

uint32_t hal_clock_ms(hal_t *hal)
{
    (void)hal;
    return (uint32_t)OSGetCount() * ROBIOS_MS_PER_COUNT;
}

/* RoBIOS timer functions take no argument, so the one firmware instance is kept here. */
static void (*timer_tick)(void *context);
static void *timer_context;

static void timer_trampoline(void)
{
    timer_tick(timer_context);
}

int hal_timer_attach_10ms(hal_t *hal, void (*tick)(void *context), void *context)
{
    timer_tick = tick;
    timer_context = context;
    hal->timer = OSAttachTimer(ROBIOS_TIMER_SCALE_10MS, timer_trampoline);
    return hal->timer == 0 ? -1 : 0;
}

void hal_timer_detach(hal_t *hal)
{
    if (hal->timer != 0)
        OSDetachTimer(hal->timer);
    hal->timer = 0;
}

/* Program flow of thesis 3.6.2: motors, serial port, encoders, timer, then read the
 * radio until exit is asked for; finally release everything. */
int main(void)
{
    static struct hal hal;
    static fw_state_t fw;

    hal.motor[HAL_LEFT] = MOTORInit(MOTOR_LEFT);
    hal.motor[HAL_RIGHT] = MOTORInit(MOTOR_RIGHT);
    OSInitRS232(SER9600, NONE, ROBOT_RADIO_PORT);
    hal.encoder[HAL_LEFT] = QUADInit(QUAD_LEFT);
    hal.encoder[HAL_RIGHT] = QUADInit(QUAD_RIGHT);
    fw_init(&fw, &hal, ROBOT_ADDR, FW_CMD_TIMEOUT_MS);
    if (hal_timer_attach_10ms(&hal, fw_tick_callback, &fw) != 0) {
        LCDPutString("timer attach failed\n");
        return 1;
    }
    while (fw_running(&fw))
        fw_poll_serial(&fw);
    /* fw_tick_10ms saw the exit command: the motors are stopped and the timer gone. */
    MOTORRelease(hal.motor[HAL_LEFT]);
    MOTORRelease(hal.motor[HAL_RIGHT]);
    QUADRelease(hal.encoder[HAL_LEFT]);
    QUADRelease(hal.encoder[HAL_RIGHT]);
    return 0;
}
