<?xml version="1.0" encoding="UTF-8"?>
<!-- A small plan using every element of the format once; tests/test_plan_xml.py checks
     what each one loads as. -->
<plan name="Everything" version="1">
  <origin lat="56.0" lon="-3.0" alt="0"/>
  <constants>
    <constant name="stdSpeed" value="1.2"/>
    <constant name="holdTime" value="30"/>
    <constant name="surveyDepth" value="5"/>
  </constants>
  <templates>
    <template name="Target">
      <goal name="Target" priority="10" payloads="camera">
        <operation>
          <investigate duration="20">
            <coordinate x="0" y="0" z="0"/>
            <tolerence><coordinate ref="stdPTol"/></tolerence>
          </investigate>
        </operation>
      </goal>
    </template>
  </templates>
  <goal name="Mission" description="everything once">
    <goal name="Survey" priority="1" payloads="sidescan camera" executionLock="true" completionLock="true">
      <constraint>
        <battery min="0.2"/>
        <payload name="sidescan" healthy="true"/>
        <time after="0" before="3600"/>
      </constraint>
      <operation><payload name="sidescan" state="on"/></operation>
      <goal name="Start">
        <operation>
          <waypoint>
            <request>
              <coordinate x="0" y="0" z="surveyDepth"/>
              <speed ref="stdSpeed"/>
              <heading value="90"/>
            </request>
            <tolerence>
              <coordinate value="3"/>
              <heading ref="stdHTol"/>
            </tolerence>
          </waypoint>
        </operation>
      </goal>
      <goal name="Low Pass">
        <dependency ref="Start"/>
        <operation>
          <waypoint>
            <request><coordinate x="0" y="40"/><altitude value="2"/></request>
          </waypoint>
        </operation>
      </goal>
    </goal>
    <goal name="Loiter">
      <dependency>
        <or>
          <completed ref="Survey"/>
          <and><message name="abort"/><not><completed ref="Start"/></not></and>
        </or>
      </dependency>
      <condition><completed ref="this"/><message name="surfaced"/></condition>
      <operation><hold duration="holdTime"><coordinate x="5" y="5"/></hold></operation>
    </goal>
    <goal name="Two Of Three">
      <dependency><atLeast k="2"><completed ref="Start"/><completed ref="Low Pass"/><completed ref="Loiter"/></atLeast></dependency>
      <operation><investigate duration="15"><coordinate x="1" y="2" z="3"/><speed value="0.5"/></investigate></operation>
    </goal>
    <goal name="Old" invalidated="true"><operation><hold duration="1"/></operation></goal>
    <goal name="Targets" priority="10" targetTemplate="Target"/>
  </goal>
</plan>
