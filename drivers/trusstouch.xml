<?xml version="1.0"?>
<!-- The trusstouch MAVLink dialect: common.xml and the result of a tactile recognition.
     Generated for Python by pymavlink's mavgen (drivers/mavlink_dialect.py). -->
<mavlink>
  <include>common.xml</include>
  <version>1</version>
  <dialect>0</dialect>
  <enums>
    <enum name="TRUSSTOUCH_RECOGNITION_SOURCE">
      <description>What asked for a recognition.</description>
      <entry value="0" name="TRUSSTOUCH_RECOGNITION_SOURCE_COMMAND">
        <description>A recognise-beam command (MAV_CMD_USER_1) on the member in the free gripper.</description>
      </entry>
      <entry value="1" name="TRUSSTOUCH_RECOGNITION_SOURCE_MISSION">
        <description>A step of the running mission: the member the robot climbed to.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="53100" name="TRUSSTOUCH_RECOGNITION">
      <description>A structural member recognised by touch: its catalogue profile, the gripper's angle-of-approach about its axis, the belief's confidence and the grasps it took.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time since the link started.</field>
      <field type="float" name="aoa" units="deg">Angle-of-approach, (-180, 180].</field>
      <field type="float" name="confidence">Posterior probability of the member, 0..1.</field>
      <field type="uint16_t" name="grasps">Grasps the recognition took.</field>
      <field type="uint16_t" name="step">Mission step, 1-based; 0 outside a mission.</field>
      <field type="uint8_t" name="source" enum="TRUSSTOUCH_RECOGNITION_SOURCE">What asked for it.</field>
      <field type="char[16]" name="member">Catalogue profile recognised, e.g. SHS50x50x4.</field>
      <field type="char[16]" name="truss_member">Tower member it was recognised on (mission), or empty.</field>
    </message>
  </messages>
</mavlink>
