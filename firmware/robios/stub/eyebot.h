/* COMPILE-CHECK STUB, NOT THE REAL RoBIOS API.
 *
 * Declares only the RoBIOS types, constants and functions that robios/hal_robios.c
 * uses, with the signatures of the RoBIOS library the thesis used, so that
 * `make -C firmware robios-check` (part of `make test`) compiles that file on the host
 * and the robot build cannot rot unseen. Nothing here is linked or run; the constants'
 * values are placeholders. The robot build uses the real eyebot.h of the RoBIOS
 * cross toolchain (gcc68) instead.
 */
#ifndef FIELDNAV_ROBIOS_STUB_EYEBOT_H
#define FIELDNAV_ROBIOS_STUB_EYEBOT_H

typedef int DeviceSemantics;
typedef int MotorHandle;
typedef int QuadHandle;
typedef int TimerHandle;
typedef void (*TimerFnc)(void);

/* Device semantics (hdt.h). */
#define MOTOR_LEFT 1
#define MOTOR_RIGHT 2
#define QUAD_LEFT 3
#define QUAD_RIGHT 4

/* Serial interfaces, speeds and handshakes. */
#define SERIAL1 1
#define SERIAL2 2
#define SERIAL3 3
#define SER9600 1
#define NONE 0

MotorHandle MOTORInit(DeviceSemantics semantics);
int MOTORRelease(MotorHandle handle);
int MOTORDrive(MotorHandle handle, int speed);

QuadHandle QUADInit(DeviceSemantics semantics);
int QUADRelease(QuadHandle handle);
int QUADRead(QuadHandle handle);

int OSInitRS232(int speed, int handshake, int interface);
int OSRecvRS232(char *buf, int interface);
int OSCheckInRS232(int interface);

int OSGetCount(void);
TimerHandle OSAttachTimer(int scale, TimerFnc function);
int OSDetachTimer(TimerHandle handle);

int LCDPutString(char *string);

#endif
