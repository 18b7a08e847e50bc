<?xml version="1.0" encoding="UTF-8"?>
<!-- Thesis Figure 5.4 ("Excerpt from a BIIMAPS XML file"), embedded verbatim as the
     goal "Waypoint 1" in a plan that defines the goal it depends on. -->
<plan name="Figure 5.4" version="1">
  <goal name="Mission">
    <goal name="Clear Area of Mines" priority="5" payloads="sidescan">
      <goal name="Search Waypoint A">
        <operation>
          <waypoint>
            <request><coordinate x="0" y="0" z="0"/></request>
            <tolerence><coordinate ref="stdPTol"/></tolerence>
          </waypoint>
        </operation>
      </goal>
      <goal name="Search Waypoint B">
        <operation>
          <waypoint>
            <request><coordinate x="0" y="40" z="0"/></request>
            <tolerence><coordinate ref="stdPTol"/></tolerence>
          </waypoint>
        </operation>
      </goal>
    </goal>
<goal name="Waypoint 1">
   <dependency ref="Clear Area of Mines"/>
   <condition>
      <completed ref="this"/>
   </condition>
   <operation>
      <waypoint enable="111000" absolute="true" local="true" mode="10">
          <request>
             <coordinate x="0" y="20" z="0"/>
             <heading ref="stdSpeed"/>
          </request>
          <tolerence>
             <coordinate ref="stdPTol"/>
             <heading ref="stdHTol"/>
          </tolerence>
      </waypoint>
   </operation>
</goal>
  </goal>
</plan>
