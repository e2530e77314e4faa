<!-- KUKA RSI Ethernet configuration for drillnormal: Cartesian corrections RKorr.X..C (POSCORR, #ABSOLUTE, base frame).
     On the controller it goes to C:\KRC\ROBOTER\Config\User\Common\SensorInterface\drillnormal_cartesian.xml,
     named by the ETHERNET object of the RSI context. IP_NUMBER and PORT are where drillnormal
     listens: drillnormal align with robot rsi://IP_NUMBER:PORT and this file as its RSI config. -->
<ROOT>
  <CONFIG>
    <IP_NUMBER>192.168.1.50</IP_NUMBER>
    <PORT>49152</PORT>
    <SENTYPE>DrillNormal</SENTYPE>
    <ONLYSEND>FALSE</ONLYSEND>
  </CONFIG>
  <SEND>
    <ELEMENTS>
      <ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL" />
      <ELEMENT TAG="DEF_AIPos" TYPE="DOUBLE" INDX="INTERNAL" />
      <ELEMENT TAG="DEF_Delay" TYPE="LONG" INDX="INTERNAL" />
    </ELEMENTS>
  </SEND>
  <RECEIVE>
    <ELEMENTS>
      <ELEMENT TAG="RKorr.X" TYPE="DOUBLE" INDX="1" HOLDON="1" />
      <ELEMENT TAG="RKorr.Y" TYPE="DOUBLE" INDX="2" HOLDON="1" />
      <ELEMENT TAG="RKorr.Z" TYPE="DOUBLE" INDX="3" HOLDON="1" />
      <ELEMENT TAG="RKorr.A" TYPE="DOUBLE" INDX="4" HOLDON="1" />
      <ELEMENT TAG="RKorr.B" TYPE="DOUBLE" INDX="5" HOLDON="1" />
      <ELEMENT TAG="RKorr.C" TYPE="DOUBLE" INDX="6" HOLDON="1" />
    </ELEMENTS>
  </RECEIVE>
</ROOT>
